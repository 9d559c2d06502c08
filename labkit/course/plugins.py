"""The course's plugins for nbgrader itself (named in ``nbgrader_config.py``; imports nbgrader).

* :class:`LatePenaltyPlugin` — nbgrader's late step (``AssignLatePenalties``, part of
  ``autograde``) asks it for each late notebook's penalty: the course's
  :class:`~labkit.course.late.LatePenalty`, with Canvas's ``LATE`` mark from the ledger.
* :class:`LmsCollectorPlugin` — ``nbgrader zip_collect`` reads the LMS download names
  with it (``python3 lab.py collect`` does more: see :mod:`labkit.course.lms`).
"""

from __future__ import annotations

from pathlib import Path

from nbgrader.plugins import FileNameCollectorPlugin, LateSubmissionPlugin

from labkit.course.course import Course
from labkit.course.late import LatePenalty, Lateness
from labkit.course.lms import LmsNames
from labkit.course.roster import Roster
from labkit.course.submissions import Ledger

__all__ = ["LatePenaltyPlugin", "LmsCollectorPlugin"]


def _coursedir(obj):
    """The CourseDirectory of the nbgrader app above ``obj`` (plugin -> preprocessor -> exporter -> app)."""
    while obj is not None:
        cd = getattr(obj, "coursedir", None)
        if cd is not None:
            return cd
        obj = getattr(obj, "parent", None)
    return None


class LatePenaltyPlugin(LatePenalty, LateSubmissionPlugin):
    """nbgrader's late-submission plugin with the course's policy (``c.LatePenalty.*``)."""

    def late_submission_penalty(self, student_id, score, total_seconds_late):
        marked, known = False, True
        cd = _coursedir(self)
        if cd is not None and cd.assignment_id not in ("", "*"):
            course = Course(cd.root)
            record = Ledger(course).get(cd.assignment_id, student_id)
            if record is not None:
                # Unknown while timestamp.txt still holds the stand-in collect wrote.
                marked = record.late_mark
                known = not (record.late_unknown
                             and course.timestamp(student_id, cd.assignment_id) == record.submitted)
        penalty = self.penalty(float(score or 0.0), Lateness(float(total_seconds_late), marked, known))
        return penalty or None


class LmsCollectorPlugin(LmsNames, FileNameCollectorPlugin):
    """nbgrader's file-name collector, knowing the Canvas, Moodle and Blackboard download names."""

    def collect(self, submitted_file: str):
        p = Path(submitted_file)
        if p.suffix not in self.valid_ext:
            return None
        gd = self.match(p.parts[-2:] if len(p.parts) > 1 else p.parts)
        if gd is None:
            return None
        root = self.config.CourseDirectory.get("root", "")
        roster = Roster.of(Course(root)) if root else Roster([])
        match = roster.resolve(gd.get("student_id"), gd.get("lms_id"), gd.get("name"))
        if match.student is None:
            return None
        out = {"student_id": match.student, "file_id": gd["file_id"]}
        if gd.get("timestamp"):
            out["timestamp"] = gd["timestamp"]
        return out
