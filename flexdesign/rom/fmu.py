"""A reduced model as an FMI 2.0 FMU: ``modelDescription.xml``, the generated C sources (the state space
embedded, the FMI 2.0 calls implemented against the standard's C interface) and a binary compiled at
export for this platform (``binaries/linux64/<id>.so``; recompile ``sources/`` elsewhere).

* a continuous ROM: Model Exchange (x' = A x + B u, y = C x + D u) and Co-Simulation in one archive; a
  Co-Simulation step is exact for inputs held over it (x <- e^(A h) x + int_0^h e^(A s) ds B u, from the
  matrix exponential of [[A, B], [0, 0]] h by scaling and squaring with a [6/6] Pade approximant, kept for
  the last step size; the one at ``DefaultExperiment`` stepSize is computed at export in double precision);
* a discrete ROM (``flexdesign rom --discrete T``): Co-Simulation only, x <- Ad x + Bd u once per sample
  time (every communication step a whole number of them), the sample time in the DefaultExperiment.

Inputs and outputs carry the ROM's names and units (N, N.m, m, rad) and start at 0; the states are
``x[k]`` (the ROM's coordinates, then their rates).  A non-finite input or state is refused (``fmi2Error``,
logged through the importer's logger); the FMU keeps its last value.

Model Exchange is stiff: the ROM's top modes (often 100 kHz and more, 2 % damped) are resolved by a
variable-step solver, and CVode (fmpy's default) stops after 500 steps between communication points.  The
default experiment therefore sets a tolerance of 1e-6 and a stop time whose fmpy sampling interval stays
below :func:`me_interval` (18 periods of the top mode), so a plain ``fmpy.simulate_fmu(path)`` runs; for a
longer run pass ``output_interval`` at most that interval, or use Co-Simulation (exact for held inputs).
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..errors import InputError
from .. import __version__

UNITS = {"m": {"m": 1}, "rad": {"rad": 1}, "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
         "s": {"s": 1}}
DEFAULT_STEP = 1e-4  # s: the Co-Simulation step whose exact update is computed at export (continuous ROMs)


def identifier(name: str) -> str:
    """A C identifier and file stem for the model (FMI's modelIdentifier)."""
    safe = "".join(c if c.isalnum() else "_" for c in name)
    return "flexdesign_" + (safe or "rom")


def _unit(name: str, output: bool) -> str:
    last = name.split(".")[-1]
    if not output:
        return {"force": "N", "moment": "N.m", "displacement": "m"}.get(last, "")
    return "rad" if last in ("rx", "ry", "rz") else "m"


def platform_folder() -> str:
    system, bits = platform.system(), "64" if platform.architecture()[0] == "64bit" else "32"
    return {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(system, system.lower()) + bits


def export(rom, path) -> dict:
    """Write the FMU (atomically); returns what was built: ``{"binary": True/False, "platform", "fmi_types"}``."""
    path = Path(path)
    A, B, C, D = (np.asarray(m, float) for m in (rom.A, rom.B, rom.C, rom.D))
    discrete = rom.sample_time is not None
    if discrete:
        A, B = rom.discrete_matrices()
    step = rom.sample_time if discrete else DEFAULT_STEP
    from .discrete import zoh
    Phi, Gam = (A, B) if discrete else zoh(A, B, step)
    model_id = identifier(rom.info.get("name") or "rom")
    digest = hashlib.sha256(b"".join(np.ascontiguousarray(m).tobytes() for m in (A, B, C, D))).hexdigest()
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"flexdesign:{model_id}:{digest}:{discrete}")) + "}"
    work = Path(tempfile.mkdtemp(prefix=".fmu.", dir=path.parent if path.parent.exists() else None))
    try:
        (work / "sources").mkdir()
        (work / "modelDescription.xml").write_text(model_description(rom, model_id, guid, discrete, step))
        (work / "sources" / f"{model_id}.c").write_text(c_source(A, B, C, D, Phi, Gam, step, guid, discrete))
        built = _compile(work, model_id)
        tmp = path.with_name(f".{path.name}.tmp")
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(work.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(work).as_posix())
        os.replace(tmp, path)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return {"binary": built, "platform": platform_folder(),
            "fmi_types": ["CoSimulation"] if discrete else ["ModelExchange", "CoSimulation"]}


def _compile(work: Path, model_id: str) -> bool:
    """The shared library for this platform with the system's C compiler; False (a source FMU) without one."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc or platform.system() == "Windows":
        return False
    out = work / "binaries" / platform_folder()
    out.mkdir(parents=True)
    suffix = ".dylib" if platform.system() == "Darwin" else ".so"
    cmd = [cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-o", str(out / f"{model_id}{suffix}"),
           str(work / "sources" / f"{model_id}.c"), "-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        raise InputError(f"rom.out: compiling the FMU's C sources failed ({(run.stderr or run.stdout).strip().splitlines()[0]})")
    return True


def model_description(rom, model_id: str, guid: str, discrete: bool, step: float) -> str:
    nu, ny, nx = len(rom.input_names), len(rom.output_names), 2 * rom.n
    variability = "discrete" if discrete else "continuous"
    rows, vr = [], 0

    def var(name, causality, unit="", initial=None, derivative=None, var_variability=None, start=True, desc=""):
        nonlocal vr
        attrs = f'name={quoteattr(name)} valueReference="{vr}" causality="{causality}" ' \
                f'variability="{var_variability or variability}"' + (f' initial="{initial}"' if initial else "") \
                + (f" description={quoteattr(desc)}" if desc else "")
        real = (f' unit="{unit}"' if unit else "") + (f' derivative="{derivative}"' if derivative else "") \
            + (' start="0"' if start else "")
        rows.append(f"    <ScalarVariable {attrs}>\n      <Real{real}/>\n    </ScalarVariable>")
        vr += 1

    for name in rom.input_names:
        var(name, "input", _unit(name, False), var_variability="continuous", desc="ROM input")
    for name in rom.output_names:
        var(name, "output", _unit(name, True), initial="calculated", start=False, desc="ROM output")
    states = [f"x[{k + 1}]" for k in range(nx)]
    for k, name in enumerate(states):
        var(name, "local", initial="exact", desc="ROM state (coordinates, then their rates)")
    if not discrete:
        for k in range(nx):
            var(f"der(x[{k + 1}])", "local", derivative=str(nu + ny + k + 1), start=False)
    state_index = " ".join(str(nu + ny + k + 1) for k in range(nx))
    input_index = " ".join(str(k + 1) for k in range(nu))
    outputs = "\n".join(f'      <Unknown index="{nu + k + 1}" dependencies="{state_index}"/>' for k in range(ny))
    derivatives = "\n".join(f'      <Unknown index="{nu + ny + nx + k + 1}" dependencies="{state_index} {input_index}"/>'
                            for k in range(nx)) if not discrete else ""
    initial = outputs + ("\n" + derivatives if derivatives else "")
    units = "\n".join(f'    <Unit name="{u}"><BaseUnit ' + " ".join(f'{k}="{v}"' for k, v in base.items()) + "/></Unit>"
                      for u, base in UNITS.items())
    me = "" if discrete else (f'  <ModelExchange modelIdentifier="{model_id}" canGetAndSetFMUstate="false" '
                              'canSerializeFMUstate="false" providesDirectionalDerivative="false">\n'
                              f'    <SourceFiles><File name="{model_id}.c"/></SourceFiles>\n  </ModelExchange>\n')
    cs = (f'  <CoSimulation modelIdentifier="{model_id}" canHandleVariableCommunicationStepSize="true" '
          'canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false">\n'
          f'    <SourceFiles><File name="{model_id}.c"/></SourceFiles>\n  </CoSimulation>\n')
    derivative_block = f"    <Derivatives>\n{derivatives}\n    </Derivatives>\n" if derivatives else ""
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" '
            f'modelName={quoteattr(rom.info.get("name") or "rom")} guid="{guid}" '
            f'description={quoteattr("flexdesign reduced model (" + str(rom.info.get("method")) + ", " + str(rom.n) + " coordinates)" + (", discrete time" if discrete else ""))} '
            f'generationTool="flexdesign {__version__}" variableNamingConvention="flat" numberOfEventIndicators="0">\n'
            f"{me}{cs}  <UnitDefinitions>\n{units}\n  </UnitDefinitions>\n"
            f'  <DefaultExperiment startTime="0"{_stop_and_tolerance(rom, discrete)} stepSize="{step:.17g}"/>\n'
            f"  <ModelVariables>\n" + "\n".join(rows) + "\n  </ModelVariables>\n"
            f"  <ModelStructure>\n    <Outputs>\n{outputs}\n    </Outputs>\n{derivative_block}"
            f"    <InitialUnknowns>\n{initial}\n    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n")


# Model Exchange under a variable-step BDF solver (fmpy's CVode): the ROM's lightly damped top modes are resolved,
# about 14 steps a period (measured: the bridge lever's 137 kHz top mode, steps of 5e-7 s), and CVode gives up
# after 500 steps between two communication points ("mxstep steps taken before reaching tout").  A
# communication interval below ME_INTERVAL_PERIODS / f_top (about 250 steps) keeps it inside that budget.
ME_INTERVAL_PERIODS = 18.0
ME_TOLERANCE = 1e-6  # the states are metres and radians of 1e-6: CVode's default 1e-5 (x nominal 1) is loose


def me_interval(rom) -> float:
    """s: the longest communication interval at which CVode integrates the continuous ROM within its default
    500 steps (the ROM's top mode resolved)."""
    top_hz = float(np.abs(np.linalg.eigvals(np.asarray(rom.A, float))).max()) / (2 * np.pi) if rom.n else 0.0
    return ME_INTERVAL_PERIODS / top_hz if top_hz > 0 else 1.0


def _stop_and_tolerance(rom, discrete: bool) -> str:
    """The default experiment's stopTime and tolerance for a continuous ROM, so that a plain
    ``fmpy.simulate_fmu(path)`` works in Model Exchange: fmpy samples ME every 10^(round(log10 stop) - 3) s, so
    the stop time is the longest power of ten whose interval stays below :func:`me_interval`."""
    if discrete:
        return ""
    stop = min(10.0 ** (np.floor(np.log10(me_interval(rom))) + 3), 10.0)
    return f' stopTime="{stop:.6g}" tolerance="{ME_TOLERANCE:g}"'


def _array(name: str, M: np.ndarray) -> str:
    flat = np.asarray(M, float).ravel()
    body = ",\n  ".join(", ".join(f"{v:.17g}" for v in flat[k:k + 6]) for k in range(0, max(len(flat), 1), 6)) or "0"
    return f"static const double {name}[{max(flat.size, 1)}] = {{\n  {body}\n}};\n"


def c_source(A, B, C, D, Phi, Gam, step, guid, discrete) -> str:
    nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    head = (f"/* generated by flexdesign {__version__}: an FMI 2.0 FMU of a linear state space (see rom/fmu.py) */\n"
            f"#define NX {nx}\n#define NU {nu}\n#define NY {ny}\n#define DISCRETE {int(discrete)}\n"
            f"#define STEP {step:.17g}\n#define GUID \"{guid}\"\n")
    return head + "".join(_array(n, M) for n, M in (("A", A), ("B", B), ("C", C), ("D", D), ("PHI0", Phi),
                                                      ("GAM0", Gam))) + C_BODY


C_BODY = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the FMI 2.0 C types (fmi2TypesPlatform.h, fmi2FunctionTypes.h of the standard) */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;
typedef struct {
    fmi2Boolean newDiscreteStatesNeeded;
    fmi2Boolean terminateSimulation;
    fmi2Boolean nominalsOfContinuousStatesChanged;
    fmi2Boolean valuesOfContinuousStatesChanged;
    fmi2Boolean nextEventTimeDefined;
    fmi2Real nextEventTime;
} fmi2EventInfo;

#define EXPORT __attribute__((visibility("default")))
#define NA (NX + NU)

typedef struct {
    double time, x[NX > 0 ? NX : 1], u[NU > 0 ? NU : 1];
    double h, phi[NX * NX > 0 ? NX * NX : 1], gam[NX * NU > 0 ? NX * NU : 1]; /* the last step's update */
    fmi2Type type;
    fmi2CallbackLogger logger; /* the importer's, to say why a call failed */
    fmi2ComponentEnvironment env;
    char name[128];
} Instance;

/* an input or state that is not a number would poison every later output: refused, and said */
static fmi2Status not_finite(Instance *m, const char *call, unsigned vr, double value) {
    if (m->logger) m->logger(m->env, m->name, fmi2Error, "logStatusError",
                             "%s: value %g for valueReference %u is not finite; the FMU keeps its last value", call,
                             value, vr);
    return fmi2Error;
}

static void matmul(const double *a, const double *b, double *c, int n, int m, int p) {
    for (int i = 0; i < n; i++)
        for (int j = 0; j < p; j++) {
            double s = 0.0;
            for (int k = 0; k < m; k++) s += a[i * m + k] * b[k * p + j];
            c[i * p + j] = s;
        }
}

/* solve X q = p for q (n x n, overwrites p): Gaussian elimination with partial pivoting */
static void solve(double *X, double *P, int n) {
    for (int c = 0; c < n; c++) {
        int r = c;
        for (int i = c + 1; i < n; i++) if (fabs(X[i * n + c]) > fabs(X[r * n + c])) r = i;
        if (r != c) for (int j = 0; j < n; j++) {
            double t = X[c * n + j]; X[c * n + j] = X[r * n + j]; X[r * n + j] = t;
            t = P[c * n + j]; P[c * n + j] = P[r * n + j]; P[r * n + j] = t;
        }
        for (int i = c + 1; i < n; i++) {
            double f = X[i * n + c] / X[c * n + c];
            for (int j = 0; j < n; j++) { X[i * n + j] -= f * X[c * n + j]; P[i * n + j] -= f * P[c * n + j]; }
        }
    }
    for (int c = n - 1; c >= 0; c--) {
        for (int j = 0; j < n; j++) {
            double s = P[c * n + j];
            for (int k = c + 1; k < n; k++) s -= X[c * n + k] * P[k * n + j];
            P[c * n + j] = s / X[c * n + c];
        }
    }
}

/* exp([[A, B], [0, 0]] h): its top blocks are the exact update of x over h with u held */
static void update_matrices(Instance *m, double h) {
    static const double c[7] = {1.0, 0.5, 5.0 / 44.0, 1.0 / 66.0, 1.0 / 792.0, 1.0 / 15840.0, 1.0 / 665280.0};
    double *X = calloc(NA * NA, sizeof(double)), *T = calloc(NA * NA, sizeof(double));
    double *N = calloc(NA * NA, sizeof(double)), *Dn = calloc(NA * NA, sizeof(double)), *W = calloc(NA * NA, sizeof(double));
    for (int i = 0; i < NX; i++) {
        for (int j = 0; j < NX; j++) X[i * NA + j] = A[i * NX + j] * h;
        for (int j = 0; j < NU; j++) X[i * NA + NX + j] = B[i * NU + j] * h;
    }
    double norm = 0.0;
    for (int i = 0; i < NA; i++) {
        double s = 0.0;
        for (int j = 0; j < NA; j++) s += fabs(X[i * NA + j]);
        if (s > norm) norm = s;
    }
    int squarings = norm > 0.5 ? (int)ceil(log2(norm / 0.5)) : 0;
    for (int i = 0; i < NA * NA; i++) X[i] /= pow(2.0, squarings);
    /* N = sum c_k X^k, D = sum (-1)^k c_k X^k */
    for (int i = 0; i < NA; i++) { N[i * NA + i] = 1.0; Dn[i * NA + i] = 1.0; T[i * NA + i] = 1.0; }
    for (int k = 1; k <= 6; k++) {
        matmul(T, X, W, NA, NA, NA);
        memcpy(T, W, sizeof(double) * NA * NA);
        for (int i = 0; i < NA * NA; i++) { N[i] += c[k] * T[i]; Dn[i] += (k % 2 ? -1.0 : 1.0) * c[k] * T[i]; }
    }
    solve(Dn, N, NA); /* N <- D^-1 N */
    for (int s = 0; s < squarings; s++) { matmul(N, N, W, NA, NA, NA); memcpy(N, W, sizeof(double) * NA * NA); }
    for (int i = 0; i < NX; i++) {
        for (int j = 0; j < NX; j++) m->phi[i * NX + j] = N[i * NA + j];
        for (int j = 0; j < NU; j++) m->gam[i * NU + j] = N[i * NA + NX + j];
    }
    m->h = h;
    free(X); free(T); free(N); free(Dn); free(W);
}

static double output(const Instance *m, int k) {
    double s = 0.0;
    for (int j = 0; j < NX; j++) s += C[k * NX + j] * m->x[j];
    for (int j = 0; j < NU; j++) s += D[k * NU + j] * m->u[j];
    return s;
}

static double derivative(const Instance *m, int k) {
    double s = 0.0;
    for (int j = 0; j < NX; j++) s += A[k * NX + j] * m->x[j];
    for (int j = 0; j < NU; j++) s += B[k * NU + j] * m->u[j];
    return s;
}

static void advance(Instance *m, const double *phi, const double *gam) {
    double x[NX > 0 ? NX : 1];
    for (int i = 0; i < NX; i++) {
        double s = 0.0;
        for (int j = 0; j < NX; j++) s += phi[i * NX + j] * m->x[j];
        for (int j = 0; j < NU; j++) s += gam[i * NU + j] * m->u[j];
        x[i] = s;
    }
    memcpy(m->x, x, sizeof(double) * NX);
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean logging) {
    if (!guid || strcmp(guid, GUID) != 0) return NULL;
    if (DISCRETE && type == fmi2ModelExchange) return NULL;
    Instance *m = calloc(1, sizeof(Instance));
    if (!m) return NULL;
    m->type = type;
    if (functions) { m->logger = functions->logger; m->env = functions->componentEnvironment; }
    snprintf(m->name, sizeof(m->name), "%s", name ? name : "flexdesign");
    m->h = STEP;
    memcpy(m->phi, PHI0, sizeof(double) * NX * NX);
    memcpy(m->gam, GAM0, sizeof(double) * NX * NU);
    return m;
}

EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                                      fmi2Boolean stopDefined, fmi2Real stop) { ((Instance *)c)->time = start; return fmi2OK; }
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return fmi2OK; }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    Instance *m = c;
    memset(m->x, 0, sizeof(m->x)); memset(m->u, 0, sizeof(m->u)); m->time = 0.0;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *m = c;
    for (size_t i = 0; i < n; i++) {
        unsigned r = vr[i];
        if (r < NU) value[i] = m->u[r];
        else if (r < NU + NY) value[i] = output(m, r - NU);
        else if (r < NU + NY + NX) value[i] = m->x[r - NU - NY];
        else if (!DISCRETE && r < NU + NY + 2 * NX) value[i] = derivative(m, r - NU - NY - NX);
        else return fmi2Error;
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *m = c;
    for (size_t i = 0; i < n; i++) {
        unsigned r = vr[i];
        if (!isfinite(value[i]) && (r < NU || (r >= NU + NY && r < NU + NY + NX)))
            return not_finite(m, "fmi2SetReal", r, value[i]);
        if (r < NU) m->u[r] = value[i];
        else if (r >= NU + NY && r < NU + NY + NX) m->x[r - NU - NY] = value[i];
        else return fmi2Error;
    }
    return fmi2OK;
}

#define NONE_OF(type) (n == 0 ? fmi2OK : fmi2Error)
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { return NONE_OF(); }
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { return NONE_OF(); }
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return NONE_OF(); }
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { return NONE_OF(); }
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { return NONE_OF(); }
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return NONE_OF(); }

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) { return fmi2Error; }
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size) { return fmi2Error; }
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s) { return fmi2Error; }
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) { return fmi2Error; }

/* Model Exchange */
EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) { return fmi2OK; }
EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    e->newDiscreteStatesNeeded = fmi2False; e->terminateSimulation = fmi2False;
    e->nominalsOfContinuousStatesChanged = fmi2False; e->valuesOfContinuousStatesChanged = fmi2False;
    e->nextEventTimeDefined = fmi2False; e->nextEventTime = 0.0;
    return fmi2OK;
}
EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return fmi2OK; }
EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noPrior, fmi2Boolean *event, fmi2Boolean *stop) {
    *event = fmi2False; *stop = fmi2False; return fmi2OK;
}
EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Instance *)c)->time = t; return fmi2OK; }
EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    if (DISCRETE || n != NX) return fmi2Error;
    for (int k = 0; k < NX; k++) if (!isfinite(x[k])) return not_finite(c, "fmi2SetContinuousStates", NU + NY + k, x[k]);
    memcpy(((Instance *)c)->x, x, sizeof(double) * NX); return fmi2OK;
}
EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    if (DISCRETE || n != NX) return fmi2Error;
    for (int k = 0; k < NX; k++) dx[k] = derivative(c, k);
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) { return n == 0 ? fmi2OK : fmi2Error; }
EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    if (DISCRETE || n != NX) return fmi2Error;
    memcpy(x, ((Instance *)c)->x, sizeof(double) * NX); return fmi2OK;
}
EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    for (size_t k = 0; k < n; k++) x[k] = 1.0;
    return fmi2OK;
}

/* Co-Simulation */
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real v[]) { return fmi2OK; }
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real v[]) { return fmi2Error; }
EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    Instance *m = c;
    if (h < 0) return fmi2Error;
    if (DISCRETE) {
        double k = h / STEP;
        long steps = lround(k);
        if (fabs(k - steps) > 1e-6 * (k > 1 ? k : 1)) return fmi2Error; /* a whole number of sample times */
        for (long s = 0; s < steps; s++) advance(m, A, B);
    } else if (h > 0) {
        if (fabs(h - m->h) > 1e-12 * h) {
            if (fabs(h - STEP) <= 1e-12 * h) { memcpy(m->phi, PHI0, sizeof(double) * NX * NX); memcpy(m->gam, GAM0, sizeof(double) * NX * NU); m->h = STEP; }
            else update_matrices(m, h);
        }
        advance(m, m->phi, m->gam);
    }
    m->time = t + h;
    return fmi2OK;
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Discard; }
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s == fmi2LastSuccessfulTime) { *v = ((Instance *)c)->time; return fmi2OK; }
    return fmi2Discard;
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Discard; }
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s == fmi2Terminated) { *v = fmi2False; return fmi2OK; }
    return fmi2Discard;
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Discard; }
"""
