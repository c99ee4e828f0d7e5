"""Progress lines: plain lines in a log (no carriage returns), rich's live bar on a terminal, nothing when quiet."""

import io

from flexdesign.progress import Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def _run(stream, quiet=False):
    p = Progress("points", quiet=quiet, stream=stream)
    p.note("meshing")
    p.start(3)
    for k in range(3):
        p.advance(failed=k == 1)
    p.close()
    return stream.getvalue()


def test_a_log_gets_one_plain_line_per_update():
    lines = _run(io.StringIO()).splitlines()
    assert lines[0].startswith("meshing [") and lines[-1].startswith("points 3/3 done, 1 failed")
    assert not any("\r" in line or "\x1b" in line for line in lines)


def test_a_terminal_gets_a_bar_and_quiet_gets_nothing():
    out = _run(Terminal())
    assert "3/3" in out and "1 failed" in out and "\x1b[" in out  # rich's bar, drawn in place
    assert _run(Terminal(), quiet=True) == "" and _run(io.StringIO(), quiet=True) == ""
