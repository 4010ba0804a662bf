"""The nullspace study (``mdc-analysis nullspace --quick``) and the centralised gradient
projection baseline (no ROS)."""

import json

import numpy as np
from test_docs_sources import SOURCE, tables

from mdc_ros.analysis import nullspace
from mdc_ros.analysis.baselines import gradient_projection
from mdc_ros.core import Chain
from mdc_ros.core.secondary import Secondary, link_clearance


def test_gradient_projection_reaches_within_limits_and_clear():
    chain = Chain([100.0] * 6)
    start = np.radians([20.0, 140.0, -30.0, 20.0, 10.0, -145.0])
    goal = np.array([250.0, 250.0])
    obstacles = np.array([[-100.0, 300.0, 40.0]])
    assert link_clearance(chain, start, obstacles)[0].min() > 0.0
    rule = Secondary(limits=nullspace.LIMITS, obstacles=obstacles, influence=100.0)
    result = gradient_projection(chain, start, goal, secondary=rule, max_iterations=1000)
    assert result.converged and result.violations == 0
    assert np.all(np.abs(result.theta) <= np.radians(150.0))
    # The null-space term moved the joints out of the barrier's band while reaching.
    assert np.max(np.abs(result.theta)) < np.radians(150.0) - 1e-3
    plain = gradient_projection(chain, start, goal, secondary=Secondary(k_null=0.0),
                                max_iterations=1000)
    assert plain.converged


def test_quick_study_writes_its_page_with_sources(tmp_path):
    results = nullspace.run(tmp_path, quick=True)
    saved = json.loads((tmp_path / 'figures' / 'nullspace.json').read_text())
    assert (tmp_path / 'figures' / results['figure']).exists()
    page = (tmp_path / 'nullspace.md').read_text()
    found = tables(page)
    assert len(found) == 6  # the runtime table (in the template) and the rates at the goal
    assert all(source and source.startswith(SOURCE) for _, _, source in found)
    for n, by_variant in saved['summary'].items():
        for name in nullspace.VARIANTS[1:]:
            assert by_variant[name]['violations'] == 0, (n, name)
        assert by_variant['p']['reached'][1] == nullspace.QUICK['report']
    # The page renders again from the saved results alone.
    assert nullspace.write_markdown(tmp_path, saved) == page
