"""seasar: software-in-the-loop autonomy for long-endurance maritime search and rescue.

The distribution installs one top-level name, ``seasar``. Its floors, top down (a module imports its own
floor or lower ones, never higher; ``tests/unit/test_layering.py`` holds the graph to it):

``seasar`` (this folder)
    the application: the ``seasar`` command line (:mod:`seasar.cli`), mission orchestration
    (:mod:`seasar.mission`), log analysis (:mod:`seasar.analysis`) and the paper's evaluations
    (:mod:`seasar.evals`).
``seasar.autonomy`` (the ``autonomy/`` folder)
    onboard decision logic: maps, search policies, planners, schedulers, learners, agents.
``seasar.sitl`` (the ``sitl/`` folder)
    the simulated world and its MAVLink autopilots.
``seasar.bridges`` (the ``bridges/`` folder)
    transports and file formats: MAVLink, Zenoh, MCAP, Rerun.

Importing this package imports nothing else (``seasar --help`` and the agents stay light).
"""
