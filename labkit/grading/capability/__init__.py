"""Grading by capability: each test judged in a process of the instructor's, against the
student's code loaded fresh in a process of its own that holds nothing else.

* :mod:`~labkit.grading.capability.closure` — the student's code a grade depends on,
  extracted from the submission's cells with :mod:`ast` and :mod:`symtable`.
* :mod:`~labkit.grading.capability.wire` — the plain data that crosses between the two.
* :mod:`~labkit.grading.capability.kit` — what the student's process can reach (a student
  build of labkit, the allowed modules) and its command line.
* :mod:`~labkit.grading.capability.student` — the student's process itself.
* :mod:`~labkit.grading.capability.link` — the judge's side of it: requests, deadlines,
  proxies for the student's functions.
* :mod:`~labkit.grading.capability.judge` — the judge process: the instructor's test cells,
  their outputs as nbgrader scores them.
"""
