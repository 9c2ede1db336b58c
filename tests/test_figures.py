"""The four paper figures of a run: written, non-trivial, for both dynamics."""

import numpy as np
import pytest

import mj_saferl
from mj_saferl.viz.figures import FIGURE_FILES, write_figures


@pytest.fixture(scope="module", params=["integrator", "unicycle"])
def run_dir(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / request.param
    kw = (
        dict(duration=1.5, alpha=10, stabiliser_margin=0.25)
        if request.param == "integrator"
        else dict(duration=20, goal_radius=1.5)
    )
    mj_saferl.run_episode(mj_saferl.resolve(dynamics=request.param, robots=5, **kw), out=out)
    return out


def test_figures_written_and_not_trivial(run_dir):
    import matplotlib.image as mpimg

    paths = write_figures(run_dir)
    assert [p.name for p in paths] == list(FIGURE_FILES)
    for p in paths:
        assert p.is_file() and p.stat().st_size > 15_000, p
        img = mpimg.imread(p)[..., :3]
        assert img.shape[0] > 300 and img.shape[1] > 400
        assert img.std() > 0.05  # not a single colour
        assert len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50


def test_figures_to_other_directory(run_dir, tmp_path):
    paths = write_figures(run_dir, out_dir=tmp_path / "figs")
    assert all(p.parent == tmp_path / "figs" and p.is_file() for p in paths)
