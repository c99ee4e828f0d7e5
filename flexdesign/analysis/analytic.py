"""Closed forms beside the FE: each :class:`~flexdesign.formulas.ClosedForm` a kind attached, evaluated
and set beside the FE figure it predicts (``results.json`` ``analytic``)."""

from __future__ import annotations


def compare(closed_forms: dict, material, results: dict) -> dict:
    """Evaluate each closed form and set it beside the FE value: {name: {analytic, fe, fe_over_analytic}}."""
    out = {}
    for name, cf in closed_forms.items():
        value = float(cf.compute(material))
        entry = {"formula": cf.formula, "unit": cf.unit, "analytic": value}
        fe = None
        if cf.fe_stiffness:
            ref, dof = cf.fe_stiffness
            fe = results["references"][ref]["stiffness"][dof][dof]
        elif cf.fe_moment_stiffness:
            ref, dof = cf.fe_moment_stiffness
            c = results["references"][ref]["compliance"][dof][dof]
            fe = 1.0 / c if c else None
        elif cf.fe_value:
            fe = cf.fe_value(results)
        if fe is not None:
            entry.update(fe=fe, fe_over_analytic=fe / value)
        out[name] = entry
    return out
