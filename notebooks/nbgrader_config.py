"""nbgrader configuration of the Lab 2 course (this folder is the course root).

Layout (nbgrader's defaults): ``source/<assignment>/`` instructor notebooks with
solutions and hidden tests; ``release/<assignment>/`` the generated student versions
(committed); ``submitted/<student>/<assignment>/``, ``autograded/``, ``feedback/`` and
``gradebook.db`` are created by the grading commands and are not committed.

Assignments: ``lab2`` (the teaching notebooks, ungraded) and ``lab2_problems`` (the graded
Problems 1-3, one notebook). Use ``python -m labkit.course ...`` from the repository
root rather than calling nbgrader by hand: it sets the run mode and shows progress.
"""

import os

c = get_config()  # noqa: F821  (provided by traitlets when nbgrader loads this file)

# The course root is this file's folder, wherever the checkout (or a test's copy of it) lives.
c.CourseDirectory.root = os.path.dirname(os.path.abspath(__file__))
c.CourseDirectory.course_id = "lab2-kinematics"

# Per-cell time limit while autograding, in seconds. The slowest legitimate cells are the
# setup cell and the cell that compiles the UR5e model (~1 s each here) and a test cell
# (labkit.grading stops a student's function after 5 s per call and 15 s per check, so a
# test cell never runs much longer than that). 30 s leaves a wide margin above all of
# them; a student's own cell that never ends (an endless loop at the top level) is
# interrupted after 30 s and the run goes on with the next cell.
c.Execute.timeout = 30
c.Execute.interrupt_on_timeout = True
# Time for all the cells of one notebook together, in seconds: the cells after it are not
# run (each says so) and the grading report names them. A whole legitimate Problems notebook
# takes ~3-5 s on a quiet 2-core machine and under 20 s under heavy load; 120 s stops a
# submission that spends its cells' 30 s one after the other (four endless cells would
# otherwise cost two minutes and more per student).
c.TrustedExecute.notebook_timeout = 120
# The other limits of a submission's sandbox (labkit.grading.nbgrader.LimitedExecute), with
# their defaults. Memory and processes hold for the whole sandbox where a cgroup can be had
# (as root, or systemd-run --user on a cgroup v2 Linux); see labkit.grading.sandbox.
# c.TrustedExecute.sandbox_memory_mb = 2048   # all the sandbox's processes and in-memory files
# c.TrustedExecute.processes = 256            # processes and threads of the sandbox
# c.TrustedExecute.memory_mb = 4096           # address space of each process
# c.TrustedExecute.tmp_mb = 256               # each of its in-memory /tmp, home and /dev/shm
# c.TrustedExecute.scratch_mb = 64            # the folder it shares with the grader
# c.TrustedExecute.max_output_kb = 1024       # all outputs of a notebook, tracebacks included
# c.TrustedExecute.require_sandbox_limits = False  # True: refuse where no cgroup can be made
# (nbgrader always keeps executing after a failing cell, so one broken problem costs only
# its own points.)

# Grades are decided outside the student's kernel, which runs in a sandbox (bubblewrap):
# see labkit.grading.nbgrader. Plain `nbgrader autograde` goes through it too.
from labkit.grading.nbgrader import configure  # noqa: E402

configure(c)

# Discussion answers in the (ungraded) task notebooks are markdown cells whose model answer
# sits between "<!-- ### BEGIN SOLUTION -->" and "<!-- ### END SOLUTION -->" (HTML comments, so
# the instructor version reads normally); the release shows "YOUR ANSWER HERE" instead. nbgrader
# only accepts a markdown *solution cell* that is also a graded cell, so these cells carry no
# nbgrader metadata, and solution regions outside solution cells must be allowed. Graded cells
# are unaffected: their regions are replaced exactly as before.
c.ClearSolutions.enforce_metadata = False

# A runaway print loop in a student's cell must not make the autograded notebook huge.
c.LimitOutput.max_lines = 200

# Feedback shows every cell's output (including the hidden tests' messages) but not the
# hidden tests' code, so the hidden configurations can be reused next year.
c.GenerateFeedback.preprocessors = [
    "nbgrader.preprocessors.GetGrades",
    "nbconvert.preprocessors.CSSHTMLHeaderPreprocessor",
    "nbgrader.preprocessors.ClearHiddenTests",
]

# =========================================================================== the course's week
# Submissions from the LMS, the late policy, the roster and the gradebook's backups. Read
# by `python3 lab.py roster|collect|autograde|status|export` (labkit.lms, labkit.roster,
# labkit.gradebook) and, where nbgrader has the setting, by nbgrader itself.

# Late policy, in one place. The due date is written into nbgrader's gradebook (the
# assignment's duedate) before collecting and autograding; nbgrader compares each
# submission's timestamp.txt with it. No zone means UTC. Example:
#   c.LabCourse.duedates = {"lab2_problems": "2026-12-01 23:59:00 Europe/Berlin"}
c.LabCourse.duedates = {}
# nbgrader's own late-submission step (AssignLatePenalties, part of `autograde`) asks
# this plugin for each late notebook's penalty: 10 % of its score per started day late
# after 15 minutes' grace, the whole score from 7 days on. nbgrader subtracts it in the
# exports (score - late_submission_penalty); the formgrader shows it per submission.
c.AssignLatePenalties.plugin_class = "labkit.gradebook.LatePenalty"
c.LatePenalty.percent_per_day = 10.0
c.LatePenalty.grace_minutes = 15.0
c.LatePenalty.max_days = 7

# Download names: Canvas, Moodle, Blackboard and plain <id>.ipynb / <id>/<any>.ipynb are
# recognised (labkit.lms.SCHEMES). Another scheme: one regular expression, applied to
# the file's absolute path, with the named groups student_id and file_id and optionally
# timestamp -- nbgrader's own setting, tried first. Example (Blackboard-like):
#   c.FileNameCollectorPlugin.named_regexp = r".*_(?P<student_id>\w+)_attempt_(?P<timestamp>[0-9\-]+)_(?P<file_id>.*)"
c.LmsCollector.schemes = ["canvas", "moodle", "blackboard", "plain"]
# `nbgrader zip_collect` reads the same names (lab.py collect adds: nothing is overwritten).
c.ZipCollectApp.collector_plugin = "labkit.lms.LmsCollector"
# Times in file names (Blackboard's attempt time) are the LMS server's local time:
c.LabCourse.lms_timezone = "UTC"
# LMS downloads stamp every file with the download time; leave this off unless the file
# times are the students' own (then a file time after the due date counts as late).
c.LabCourse.trust_file_times = False

# Grades back to the LMS (`lab.py export --lms canvas|moodle`): the assignment's column
# name there. Canvas: "<title> (<assignment id>)" as in its own gradebook export.
c.LabCourse.lms_columns = {"lab2_problems": "Lab 2 problems"}

# Before each autograde run the gradebook is copied to backups/gradebook-<UTC time>.db;
# this many copies are kept.
c.LabCourse.gradebook_backups = 10
