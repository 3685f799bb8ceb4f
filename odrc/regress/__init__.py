"""Yaw-tracking regression suite: scenario x controller runs compared with committed baselines.

A *case* is one scenario run with one controller, a fixed seed and a fixed duration; its
*baseline* is a JSON file ``<scenario>__<controller>.json`` in ``tests/baselines/`` (or a folder
of your own, ``--baselines DIR``) that holds every metric of the run's ``metrics.json`` and how
it is judged (:mod:`.baselines`).

One module per job:

* :mod:`.cases` -- choosing the cases (the baseline files, ``--scenarios``, ``--controllers``,
  ``--update``) and the one check of a controller name (:func:`.cases.accept_controller`);
* :mod:`.runs` -- :class:`~.runs.Case` and running cases, in parallel worker processes;
* :mod:`.baselines` -- the baseline files: schema, read, write, the ``--update`` diff;
* :mod:`.judge` -- the rules (direction, tolerance) and the verdict on each metric;
* :mod:`.suite` -- a case judged against its file, and the whole suite run and judged;
* :mod:`.report` -- the tables and the summary ``odrc regress`` prints;
* :mod:`.junit` -- the JUnit XML report for CI test reporters (``--junit-xml``);
* :mod:`.roundoff` -- how far round-off moves the metrics (why the tolerances are what they are).

The command line is :mod:`odrc.regress_cli`.
"""
