"""Bad datasets (part of the reliability catalogue, docs/reliability.md): a dataset with a missing key, a wrong
dtype or shape, mismatched lengths, NaN rewards or an episode boundary without its flag is refused with an error
naming it; a truncated dataset file in the cache is made again, and says so."""
import numpy as np
import pytest

from tinyoraac import data
from tinyoraac.utils import TinyOraacError


def _saved_dataset(tmp_path, mutate):
    ds = data.make("hopper-medium-paper", size=3000, seed=0, verbose=False)   # its hopper falls: terminals
    mutate(ds)
    return ds


@pytest.mark.parametrize("case, mutate, message", [
    ("missing key", lambda d: d.pop("terminals"), "missing the key 'terminals'"),
    ("wrong dtype", lambda d: d.__setitem__("rewards", d["rewards"].astype(np.float64)), "float32"),
    ("wrong shape", lambda d: d.__setitem__("actions", d["actions"][:, :1].ravel()), "dimensions"),
    ("mismatched lengths", lambda d: d.__setitem__("rewards", d["rewards"][:-5]), "rows"),
    ("NaN rewards", lambda d: d["rewards"].__setitem__(7, np.nan), "NaN"),
    ("boundary without its flag", lambda d: d["terminals"].__setitem__(np.flatnonzero(d["terminals"])[0], False),
     "boundary"),
])
def test_catalogue_bad_dataset_contents(case, mutate, message, tmp_path):
    ds = _saved_dataset(tmp_path, mutate)
    with pytest.raises(TinyOraacError, match=message):
        data.validate(ds)


def test_catalogue_truncated_dataset_file_is_regenerated(tmp_path, capsys):
    path = data.dataset_path("hopper-medium", 3000, 0, tmp_path / "datasets")
    data.save(data.make("hopper-medium", size=3000, seed=0, verbose=False), path)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 3])
    ds = data.load("hopper-medium", size=3000, seed=0, cache=tmp_path / "datasets", verbose=False)
    assert len(ds["rewards"]) == 3000 and "regenerating" in capsys.readouterr().err
