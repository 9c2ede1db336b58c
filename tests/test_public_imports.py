"""The public imports of release 0.1 (its README and its modules, before the subpackage layout of b12f445)
still work after the restructure; tests/test_readme.py checks the names the README of today mentions."""

import pytest

# every mj_saferl name the README of 0.1 mentions (git show b12f445~1:README.md)
README_0_1 = [
    "mj_saferl.Config",
    "mj_saferl.resolve",
    "mj_saferl.run_episode",
    "mj_saferl.campaign.Task",
    "mj_saferl.campaign.run_campaign",
    "mj_saferl.compare.run_compare",
    "mj_saferl.controller.SafeCriticController",
    "mj_saferl.critic.CriticParams",
    "mj_saferl.dynamics.INTEGRATOR",
    "mj_saferl.figures.write_figures",
    "mj_saferl.methods.register_method",
    "mj_saferl.metrics.episode_metrics",
    "mj_saferl.render.render_video",
]
# the top-level names of 0.1 and the main names of each of its modules
MODULES_0_1 = [
    "mj_saferl.ConfigError",
    "mj_saferl.PRESETS",
    "mj_saferl.load_toml",
    "mj_saferl.to_toml",
    "mj_saferl.SafeCriticController",
    "mj_saferl.CriticParams",
    "mj_saferl.scenario.Config",
    "mj_saferl.scenario.resolve",
    "mj_saferl.scenario.SCENARIOS",
    "mj_saferl.scenario.make_episode",
    "mj_saferl.scenario.goal_positions",
    "mj_saferl.scenario.validate",
    "mj_saferl.baselines.OrcaMethod",
    "mj_saferl.baselines.CbfMethod",
    "mj_saferl.baselines.goal_velocity",
    "mj_saferl.baselines.si_to_unicycle",
    "mj_saferl.methods.METHODS",
    "mj_saferl.methods.make_method",
    "mj_saferl.methods.MethodSetup",
    "mj_saferl.episode.run_episode",
    "mj_saferl.audit.SafetyViolation",
    "mj_saferl.guard.check_step_size",
    "mj_saferl.potential.neighbour_pairs",
    "mj_saferl.kernel.run",
    "mj_saferl.basis",
    "mj_saferl.sim.Sim",
    "mj_saferl.cli.main",
]


@pytest.mark.parametrize("name", README_0_1 + MODULES_0_1)
def test_a_public_name_of_release_0_1_imports(name, import_dotted):
    try:
        import_dotted(name)
    except LookupError as exc:
        pytest.fail(f"{name}: {exc}")


def test_the_moved_modules_are_the_new_ones():
    import mj_saferl.baselines
    import mj_saferl.methods.orca
    import mj_saferl.render
    import mj_saferl.viz.render

    assert mj_saferl.render is mj_saferl.viz.render
    assert mj_saferl.baselines.OrcaMethod is mj_saferl.methods.orca.OrcaMethod
