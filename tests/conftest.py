"""The order in which the test files reach the pytest-xdist workers.

From an empty kernel cache, the suite's time is numba compiling the loops (about 2850 s of the
3000 s of CPU of a cold run on the project's 2-core machine), and `--dist=loadfile` keeps each
file on one worker. xdist hands out the files in the order of the collection
(`--no-loadscope-reorder`, pyproject.toml), so the files that compile the most go first: the
longest first is what keeps the two workers' shares even to the end. In the order xdist chose
by itself (by the number of tests), tests/test_envs.py, which compiles five environment steps
of its own (~820 s), came seventh to one worker, and the two workers' compiles ended 1641 and
1208 s in (0.7.4, `-p compilelog` of a cold run).

`HEAVY_FIRST` lists the files by their compile time in that run, most first; the others follow
in their usual order. Within a file the order is kept. No test depends on this order.
"""

from __future__ import annotations

# Seconds of numba compile per file, cold run of 0.7.4 (both workers, top-level compiles):
# envs 823, baselines 411, lanes_controllers 310, cli_errors 190 (fl's loops, first to need
# them), lanes 185, controllers 171, claims_asmc 166, wind 163, study_vehicles 117, sweep 110,
# engine 90, rigid_body 52, lanes_rigid_body 27.
HEAVY_FIRST = (
    "test_envs.py",
    "test_baselines.py",
    "test_lanes_controllers.py",
    "test_cli_errors.py",
    "test_lanes.py",
    "test_controllers.py",
    "test_claims_asmc.py",
    "test_wind.py",
    "test_study_vehicles.py",
    "test_sweep.py",
    "test_engine.py",
    "test_rigid_body.py",
    "test_lanes_rigid_body.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))    # a stable sort
