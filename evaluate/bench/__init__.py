"""``python -m evaluate bench [--quick] [--json FILE] [--only SECTION ...]``: the speed benchmark.

Every figure is measured in this process, pinned to one CPU while the benchmark runs (no worker
processes; the Willow Garage episode runs in one child process, pinned the same way, so that its
peak memory is its own), after the compiled (numba) kernels were warmed up by short episodes on
``small``. Each figure is the median of several runs (``runs`` in the JSON); a latency is the
median (and 95th percentile) over the decisions of its episodes.

Sections (``--only`` picks some) and their figures:

- ``lidar``: rays per second of ``Lidar.scan`` (ground-truth ray casting plus range noise),
  batched over 3 robots, 360 beams, 8 m, on the 0.05 m ``hospital`` grid, from random free
  poses; in the same run, the rays per second of the dense brute-force reference caster
  (``sensors.lidar.reference_first_hit_cells``: every beam marched in 0.01-cell steps) on the
  same poses, their ratio, and the share of beams whose first wall cell both agree on.
- ``mapping``: scans per second of ``LogOddsMap.integrate`` (one 360-beam scan into a map of the
  ``hospital`` grid's size).
- ``sim``: the whole simulation, 3 robots on ``hospital``, ``slam="pose_graph"``, driven by the
  cheap ``frontier`` coordinator with ``done_coverage=1`` (the episode runs to its time limit
  unless no frontier is left). A **tick** is one ``Simulation.tick()``: ``dt_s`` of simulated
  time for every robot (motion, odometry, keyframe scans, mapping, SLAM, goal checks);
  **robot-ticks/s** = ticks/s x robots. Two throughputs: (a) **ticks only**, the wall time
  inside ``Simulation.tick`` (the ticks between decision points; the target is
  judged on this one); (b) **whole episode**, the wall time of ``env.reset`` and of every
  ``env.step`` and ``coordinator.act``, decisions included. Then the **share of time** of each
  part in one more such episode whose functions are wrapped with timers for that run only
  (exclusive times: a part's time leaves out the time of the other parts it calls), as a
  percentage of that episode's wall time: lidar (``Lidar.scan``), mapping
  (``LogOddsMap.integrate`` outside map corrections), SLAM optimisation (``PoseGraph.optimize``),
  map rebuild (``LogOddsMap.move_scans``, with the integrations it makes), merge
  (``MapMerger.merged_logodds``), frontier detection
  (``Simulation.candidates``), planning (``Navigator.plan`` / ``assign`` / ``blocked``,
  ``planning.traversal_cost`` / ``path_is_blocked``), coordinator (``coordinator.act`` less the
  server calls it makes), and, to locate the rest: server services, the SLAM front end
  (``GraphSLAM.update`` / ``add_scan``: odometry, keyframes, loop-closure search), the rest of
  the ticks (``Simulation.tick``: robot motion, goal checks), the rest of the decisions
  (coverage, unknown fraction), observations and infos, and what is left (reset, ``env.step``
  bookkeeping). The functions each part times are the table ``evaluate.probes.STAGES``; one
  that is not found (the simulator changes) is reported and its time falls into the parts
  around it.
- ``decisions``: per scripted coordinator (``policies.scripted()``; ``rl`` needs a model), 3
  robots on ``hospital``: a **decision** is one decision point (stage ``decide`` of
  ``evaluate.probes.STAGES``: merged map, candidate table, one path search per idle robot)
  plus the ``coordinator.act`` that
  answers it; latency median and p95 [ms] over the decisions of the episode, and decisions/s =
  decisions / their summed latency. Then ``acslam``'s episode again with its candidates ranked
  on a 0.2 m grid (``planner_resolution_m=0.2``; the first at the map's resolution, None): the
  latency median, the episode's wall time and the coverage at its end, both ways.
- ``maps``: the decision point's map work, 3 robots on ``hospital``: at every decision point,
  the merged map and every robot's OpenCV frontier list, as the simulation computes them
  (updated on the cells that changed) and from scratch (every map warped and every crop
  classified whole), on the same maps; medians [ms] over the decisions, and the median
  per-decision ratio.
- ``willow``: wall time (env construction, reset, every step and act) and peak memory (the
  child process's peak resident size, ``VmHWM``: not ``ru_maxrss``, which Linux carries over
  from the benchmark's own process; the child also ran a short warm-up episode) of a 1200 s,
  3-robot ``acslam`` episode on the shipped ``willow_garage`` map (``--willow-map`` YAML for
  another; left out when the file is not there), env defaults otherwise.
- ``scaling``: robot-ticks/s (ticks only, as in ``sim``) for 1, 2, 4, 8 and 16 robots on
  ``office`` (all starting within 4 m of one another: the default 1 m has no room for 16), and
  for 3 robots on office plans of about 150 (``small``), 1200 (procedural, seed
  2), 2000 (``office``) and 8000 m² (procedural, seed 2); the output gives each plan's free area.
- ``rl``: decisions/s of the central wrapper (``CentralEnv`` as ``python -m train central``
  builds it) on ``hospital``, env only (random valid actions from ``action_masks()``), in this
  process and as a ``SubprocVecEnv`` of 2 processes (unpinned for that figure; a failure is
  reported as a missing figure with its reason).
- ``protocol``: the ``paper`` sweep preset's projected wall time on 2 workers, from one sampled
  episode per map x method (``evaluate.episode.run_job``), scaled to the preset's episode
  length by simulated time under ``--quick`` (see ``evaluate.bench.protocol``).

``--quick`` (the CI smoke test) runs every section with fewer runs and shorter episodes, and the
Willow episode for 60 simulated seconds: a shortened figure is marked ``*`` and its target is
not judged when the shortening changes what it means (the Willow figures). ``--json FILE``
writes one object: ``machine`` (CPU, cores, Python and library versions, the load average at
the start and end: other work on the machine slows every figure), ``quick``,
``settings``, ``figures`` (``key -> {label, value, unit, target: {op, value} | null, met,
runs, shortened, note}``; ``met`` is null where there is no target or it is not judged) and
``missing`` (functions not found for the time shares), ``share_by_method`` (the same shares
per wrapped function, largest first).

One module per section (``lidar``, ``mapping``, ``sim`` with ``profiler``, ``decisions``,
``maps``, ``willow``, ``scaling``, ``rl``, ``protocol``), over ``common`` (settings, budgets,
machine), ``figures`` and ``episodes`` (the timed episode); ``runner`` runs them in order.
"""

from .common import FULL, QUICK, SECTIONS, Budget, machine_info
from .episodes import EpisodeStats, timed_episode, warm_up
from .figures import Figure, Report, Target
from .profiler import SHARE_PARTS, Profiler
from .runner import SECTION_FUNCTIONS, main, run
from .willow import child_main

__all__ = [
    "FULL",
    "QUICK",
    "SECTIONS",
    "SECTION_FUNCTIONS",
    "SHARE_PARTS",
    "Budget",
    "EpisodeStats",
    "Figure",
    "Profiler",
    "Report",
    "Target",
    "child_main",
    "machine_info",
    "main",
    "run",
    "timed_episode",
    "warm_up",
]
