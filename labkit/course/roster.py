"""The class list: who is in the course and how the LMS's ids map to them.

``python3 lab.py roster CLASSLIST.csv`` imports a class list into nbgrader's gradebook
(students with names and email, shown by the formgrader) and keeps it as
``<course>/roster.csv``, the list that ``status`` and ``export`` go through: every
rostered student appears there, submitted, late or missing.

A class list is any of:

* a plain CSV with the columns ``id, first_name, last_name, email`` and optionally
  ``lms_id`` (the student's id in the LMS's download file names: the Canvas user ID,
  Moodle's participant number or the Blackboard username), ``login`` and ``section``;
* a Canvas gradebook export (``Student, ID, SIS User ID, SIS Login ID, Section, ...``):
  the nbgrader id is the SIS User ID (else the SIS Login ID, else the Canvas ID), and the
  Canvas ID becomes ``lms_id``, so Canvas's download names map onto the roster;
* a Moodle grading worksheet (``Identifier`` = ``Participant 12345``, ``Full name``,
  ``ID number``, ``Email address``) or participant export (``First name``, ``Last name``,
  ``ID number``, ``Email address``): the nbgrader id is the ID number (else the email
  address), the participant number becomes ``lms_id``.

The nbgrader id of a collected file is found by :meth:`Roster.resolve`: the LMS id, then
the id, login or LMS id equal to the id in the file name, then the name (Canvas's
``lastfirst``, Moodle's ``First Last``) when exactly one rostered student has it.
Without a match the id from the file name is used as it is (an *orphan*, healed by the
next ``collect`` once the roster knows the id: see :mod:`labkit.course.submissions`).
"""

from __future__ import annotations

import csv
import re
from dataclasses import asdict, dataclass, fields

from labkit.course.course import Course

__all__ = ["Person", "Roster", "Match", "read_class_list", "import_roster", "load", "usable_id", "ROSTER_FILE"]

ROSTER_FILE = "roster.csv"


@dataclass
class Person:
    id: str
    first_name: str = ""
    last_name: str = ""
    email: str = ""
    lms_id: str = ""
    login: str = ""
    section: str = ""

    @property
    def name(self) -> str:
        return " ".join(p for p in (self.first_name, self.last_name) if p)


def name_key(name: str) -> str:
    """A name compared the way LMS file names spell it: lower case, letters and digits only."""
    return re.sub(r"[\W_]+", "", name or "").casefold()


ALIASES = {
    "id": ("id", "student_id", "student id", "username", "user"),
    "first_name": ("first_name", "first name", "firstname", "given name"),
    "last_name": ("last_name", "last name", "lastname", "surname", "family name"),
    "email": ("email", "email address", "e-mail", "mail"),
    "lms_id": ("lms_id", "lms id", "lms_user_id", "canvas id"),
    "login": ("login", "login id", "sis login id"),
    "section": ("section", "sections", "group", "groups"),
}


def column_of(header: dict[str, str], field: str) -> str | None:
    for alias in ALIASES[field]:
        if alias in header:
            return header[alias]
    return None


def read_class_list(path) -> list[Person]:
    """The people of a class-list CSV in any of the formats above (see the module docstring)."""
    with open(path, newline="", encoding="utf-8-sig") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return []
    header = {h.strip().casefold(): h for h in rows[0].keys() if h}
    people: list[Person] = []
    if "sis user id" in header and "student" in header:  # Canvas gradebook export
        for r in rows:
            student = (r.get(header["student"]) or "").strip()
            if not student or "Points Possible" in student or student in ("Student, Test", "Test Student"):
                continue
            last, _, first = student.partition(",")
            canvas_id = (r.get(header.get("id", "ID")) or "").strip()
            sis = (r.get(header["sis user id"]) or "").strip()
            login = (r.get(header.get("sis login id", "")) or "").strip() if "sis login id" in header else ""
            people.append(Person(id=sis or login or canvas_id, first_name=first.strip(), last_name=last.strip(),
                                 lms_id=canvas_id, login=login,
                                 section=(r.get(header.get("section", "")) or "").strip() if "section" in header else ""))
    elif "identifier" in header and "full name" in header:  # Moodle grading worksheet
        for r in rows:
            full = (r.get(header["full name"]) or "").strip()
            first, _, last = full.rpartition(" ")
            number = re.sub(r"\D", "", r.get(header["identifier"]) or "")
            idnumber = (r.get(header["id number"]) or "").strip() if "id number" in header else ""
            email = (r.get(header["email address"]) or "").strip() if "email address" in header else ""
            people.append(Person(id=idnumber or email, first_name=first or last, last_name=last if first else "",
                                 email=email, lms_id=number))
    else:
        if "id number" in header:  # Moodle participants export
            header["id"] = header["id number"]
        id_col = column_of(header, "id")
        if id_col is None:
            raise ValueError(f"{path}: no id column (expected one of: {', '.join(ALIASES['id'])}, "
                             "or a Canvas gradebook export or Moodle grading worksheet)")
        for r in rows:
            values = {f: (r.get(c) or "").strip() for f in ALIASES if (c := column_of(header, f))}
            if not values.get("id") and values.get("email"):
                values["id"] = values["email"]
            if values.get("id"):
                people.append(Person(**values))
    bad = [p.id for p in people if not usable_id(p.id)]
    if bad:
        raise ValueError(f"{path}: ids nbgrader cannot use as folder names: {', '.join(bad[:5])} "
                         "(letters, digits, _ . - @ only)")
    dup = sorted({p.id for p in people if [q.id for q in people].count(p.id) > 1})
    if dup:
        raise ValueError(f"{path}: ids listed twice: {', '.join(dup[:5])}")
    return people


def usable_id(sid: str) -> bool:
    """Whether ``sid`` can be an nbgrader student id (a folder name): letters, digits, ``_ . - @ +``."""
    return bool(re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.@+-]*", sid or ""))


def import_roster(course: Course, path) -> list[Person]:
    """Import a class list: students into nbgrader's gradebook, the list into ``roster.csv``.

    Students already in the gradebook are updated (names, email, LMS id), never removed;
    the new list replaces ``roster.csv``. Returns the people imported.
    """
    people = read_class_list(path)
    if not people:
        raise ValueError(f"{path}: no students in it")
    with course.gradebook() as gb:
        for p in people:
            gb.update_or_create_student(p.id, first_name=p.first_name or None, last_name=p.last_name or None,
                                        email=p.email or None, lms_user_id=p.lms_id or None)
    with open(course.file(ROSTER_FILE), "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, [f.name for f in fields(Person)])
        w.writeheader()
        w.writerows(asdict(p) for p in people)
    return people


def load(course: Course) -> list[Person]:
    """The course's roster (``roster.csv``), empty when none was imported."""
    path = course.file(ROSTER_FILE)
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        return [Person(**{k: v or "" for k, v in r.items() if k in Person.__dataclass_fields__})
                for r in csv.DictReader(fh)]


@dataclass(frozen=True)
class Match:
    """Who a download's file belongs to: ``student`` (None: nobody) and ``how`` it was found;
    ``rostered`` is False for an orphan (an id from the file name the roster does not know)."""

    student: str | None
    how: str
    rostered: bool


class Roster:
    """Look-ups from what an LMS file name says to the rostered student."""

    def __init__(self, people: list[Person]):
        self.people = list(people)
        self.by_id = {p.id: p for p in self.people}
        self.ids: dict[str, set[str]] = {}
        self.names: dict[str, set[str]] = {}
        for p in self.people:
            for v in {p.id, p.login, p.lms_id} - {""}:
                self.ids.setdefault(v.casefold(), set()).add(p.id)
            for v in {name_key(p.last_name + p.first_name), name_key(p.first_name + p.last_name)} - {""}:
                self.names.setdefault(v, set()).add(p.id)

    @classmethod
    def of(cls, course: Course) -> "Roster":
        """The course's roster."""
        return cls(load(course))

    def __bool__(self) -> bool:
        return bool(self.people)

    def __contains__(self, sid: str) -> bool:
        return sid in self.by_id

    def resolve(self, student_id: str | None = None, lms_id: str | None = None,
                name: str | None = None) -> Match:
        """Who a file is from, by its ``lms_id``, then ``student_id``, then ``name``."""
        for value, how in ((lms_id, "LMS id"), (student_id, "id")):
            hits = self.ids.get((value or "").casefold(), set())
            if len(hits) == 1:
                return Match(next(iter(hits)), f"roster, by {how}", True)
        hits = self.names.get(name_key(name or ""), set())
        if len(hits) == 1:
            return Match(next(iter(hits)), "roster, by name", True)
        sid = student_id or lms_id
        if not sid:
            return Match(None, "no id in the file name", False)
        return Match(sid, "file name (not on the roster)" if self.people else "file name", not self.people)
