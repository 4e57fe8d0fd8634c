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


def test_parse_settings_reads_json_values_and_keeps_strings():
    from tinyoraac.utils import parse_settings
    got = parse_settings(["mu=0.05", "actor_hidden=[16, 16]", "actor_zero_init=false", "distortion=cvar:0.25"])
    assert got == {"mu": 0.05, "actor_hidden": [16, 16], "actor_zero_init": False, "distortion": "cvar:0.25"}


def test_parse_settings_names_a_malformed_item_and_the_hint():
    import pytest
    from tinyoraac.utils import TinyOraacError, parse_settings
    for item in ("mu", "=3", "not a key=1"):
        with pytest.raises(TinyOraacError, match="KEY=VALUE with KEY one of the fields"):
            parse_settings([item], "one of the fields")
