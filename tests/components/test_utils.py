"""The progress line: a terminal or a Jupyter stream gets one overwritten line, a log file gets plain lines."""
import io

from tinyoraac.utils import Progress


class _JupyterStream(io.StringIO):
    """Stands in for ipykernel's OutStream (not a tty, but renders carriage returns)."""


_JupyterStream.__module__ = "ipykernel.iostream"


def _run(stream, monkeypatch, quiet=None):
    if quiet is None:
        monkeypatch.delenv("TINYORAAC_QUIET", raising=False)
    else:
        monkeypatch.setenv("TINYORAAC_QUIET", quiet)
    with Progress(3, "train", stream=stream, every=0.0) as p:
        for _ in range(3):
            p.update(1, loss=0.5)
    return stream.getvalue()


def test_a_log_file_gets_one_plain_line_per_print(monkeypatch):
    out = _run(io.StringIO(), monkeypatch)
    assert "\r" not in out and out.count("\n") == 3 and "train 3/3" in out and "loss=0.5" in out


def test_a_jupyter_stream_gets_one_overwritten_line(monkeypatch):
    out = _run(_JupyterStream(), monkeypatch)
    assert out.count("\r") == 3 and out.count("\n") == 1 and out.endswith("\n") and "train 3/3" in out


def test_quiet_prints_nothing(monkeypatch):
    assert _run(io.StringIO(), monkeypatch, quiet="1") == ""


def test_in_a_running_kernel_one_display_is_updated_in_place(monkeypatch):
    """A saved notebook keeps one progress line per run: the first print makes a display, the others update it."""
    from IPython.core import interactiveshell
    import IPython.display
    shown = []

    class Handle:
        def update(self, obj):
            shown.append(("update", obj.data))
    monkeypatch.setattr(interactiveshell.InteractiveShell, "initialized", classmethod(lambda cls: True))
    monkeypatch.setattr(IPython.display, "display", lambda obj, display_id: shown.append(("new", obj.data))
                        or Handle())
    stream = _JupyterStream()
    out = _run(stream, monkeypatch)
    assert out == "" and [kind for kind, _ in shown] == ["new", "update", "update"]
    assert shown[-1][1].startswith("train 3/3") and "loss=0.5" in shown[-1][1]
