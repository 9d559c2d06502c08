"""The sanitizer: what a submission holds, made inert, whatever reader shows it.

Every output and every cell of a submission comes from the student -- the outputs from a
kernel the student controls completely. :func:`clean_notebook` (each cell through
:func:`clean_cell`, each output through :func:`clean_output`) keeps, per output MIME type:
``text/plain``, ``text/latex``, ``application/json`` and base64 PNG/JPEG/GIF as they are;
``text/html`` passed through an allowlist sanitizer (:func:`clean_html`); ``text/markdown``
rendered and sanitized when it holds raw HTML (:func:`safe_markdown`); everything else
(``application/javascript``, widget views, ``image/svg+xml``, unknown types) is dropped, with a
``text/plain`` note when nothing textual is left. Markdown cells are treated like
``text/markdown``; raw cells are sanitized as HTML; attachments keep only raster images; output
metadata keeps only image sizes; execution counts, stream names, cell ids and tags are checked,
the cell metadata that folds away a source or outputs is removed, the notebook's saved widget
state is removed. The pages that show a submission use it through :mod:`labkit.grading.pages`.

Nothing a submission writes may lay itself over the page showing it (the feedback page's score
table, the formgrader's score fields and navigation): those pages are styled by bootstrap and
nbconvert, whose classes (``navbar-fixed-top``, ``modal-backdrop in``, ``affix``, ...) position
and stack elements. So of the classes only an allowlist is kept -- what nbconvert's own markdown
rendering writes: Pygments' token classes on ``<span>`` in a ``<div class="highlight">``, the
headings' ``<a class="anchor-link">`` -- plus this module's wrapper; inline styles keep text,
colour and table spacing only (each value from a pattern: no position, margin, size, display,
float, transform or z-index); ``align`` only aligns text; ids and names get a ``user-content-``
prefix, so none equals one of the page's.

The sanitizer is nbconvert's own: ``turbohtml.clean``, which nbconvert uses for its
``SanitizeHTML`` preprocessor and ``clean_html`` filter. Using it keeps one HTML parser for the
data and for the pages (no parser differential between the two layers) and adds no dependency;
it parses into a WHATWG tree, filters against an allowlist and serializes once, with a
non-configurable baseline (no ``<script>``, no ``on*`` attribute, no ``javascript:`` URL).
``bleach`` is end of life; ``nh3`` would add a second parser next to nbconvert's.

What is kept for the course's own outputs: PNG figures (``image/png`` and ``data:image/png``
``<img>``), videos (``<video>``/``<source>`` with ``data:video/mp4`` URIs, as
:mod:`mediapy` writes them), tables, formatted text, and math (MathJax typesets ``$...$``
text in the pages; it is loaded with its ``Safe`` extension).
"""

from __future__ import annotations

import base64
import binascii
import contextvars
import hashlib
import html
import json
import re

from nbformat import NotebookNode
from nbformat.v4 import new_output
from pygments.token import STANDARD_TYPES  # the classes of nbconvert's code highlighting
try:  # nbconvert's own sanitizer (a dependency of nbconvert 7.18)
    from turbohtml.clean import OnDisallowed, Policy, Sanitizer
except ImportError as exc:  # pragma: no cover (an older nbconvert)
    raise ImportError("labkit.grading.pages needs nbconvert's HTML sanitizer turbohtml: "
                      "pip install 'nbconvert>=7.18' (or 'turbohtml>=1.16')") from exc

__all__ = ["clean_html", "safe_markdown", "render_markdown", "clean_output", "clean_cell", "clean_notebook",
           "RASTER", "TEXTUAL"]

#: Output MIME types shown as they are (text is escaped by every reader; images are base64).
RASTER = ("image/png", "image/jpeg", "image/gif")
TEXTUAL = ("text/plain", "text/latex", "application/json")

# --------------------------------------------------------------------------- the sanitizer

_TAGS = frozenset("""a abbr b bdi bdo blockquote br caption cite code col colgroup dd del details dfn div dl dt
    em figcaption figure h1 h2 h3 h4 h5 h6 hr i img ins kbd li mark ol p pre q rp rt ruby s samp small source
    span strong sub summary sup table tbody td tfoot th thead time tr u ul var video wbr""".split())
# The pages are nbconvert's and bootstrap's: a submission using their classes (navbar-fixed-top,
# modal-backdrop in, affix, ...) would lay its own content over the page's scores and grading
# controls. Kept are only the classes nbconvert's markdown rendering writes, each on the one tag it
# writes it on: Pygments' token classes (code highlighting, inside ``div.highlight``), the
# headings' anchor links, and this module's own wrapper. In the pages' stylesheets these only
# colour text (the anchor link is hidden until its heading is hovered).
_CLASSES = {
    "span": frozenset(STANDARD_TYPES.values()) - {""},
    "div": frozenset({"highlight", "labkit-sanitized"}),
    "a": frozenset({"anchor-link"}),
}
# align only where it aligns text (on <img> or <table> it floats the element).
_ALIGNED = "div p h1 h2 h3 h4 h5 h6 caption td th tr thead tbody tfoot col colgroup".split()
_ALIGN = frozenset({"left", "right", "center", "justify"})
_ATTRIBUTES = {
    "*": frozenset({"id", "title", "style", "lang", "dir"}),
    "a": frozenset({"href", "name", "rel"}),  # rel: always set to noopener noreferrer nofollow
    "img": frozenset({"src", "alt", "width", "height"}),
    "video": frozenset({"controls", "width", "height", "loop", "autoplay", "muted", "playsinline", "preload"}),
    "source": frozenset({"src", "type"}),
    "td": frozenset({"colspan", "rowspan"}),
    "th": frozenset({"colspan", "rowspan", "scope"}),
    "col": frozenset({"span"}),
    "colgroup": frozenset({"span"}),
    "ol": frozenset({"start", "type", "reversed"}),
    "details": frozenset({"open"}),
    "table": frozenset({"border"}),
    "time": frozenset({"datetime"}),
}
_VALUES: dict[str, dict[str, frozenset]] = {tag: {"class": names} for tag, names in _CLASSES.items()}
for _tag in _ALIGNED:
    _VALUES.setdefault(_tag, {})["align"] = _ALIGN
for _tag, _names in _VALUES.items():
    _ATTRIBUTES[_tag] = _ATTRIBUTES.get(_tag, frozenset()) | set(_names)
# Inline styles: text, colour and the cell spacing of tables (markdown's column alignment, pandas'
# and mediapy's tables), each value from a short pattern. Nothing that moves, sizes, stacks or
# hides an element (no position, margin, width, height, display, float, transform, z-index, font
# size), and no URL.
_LENGTHS = r"\A(?:(?:0|\d{1,2}(?:\.\d+)?(?:px|em|rem|ex|pt|%))\s*){1,4}\Z"
_COLOUR = r"\A(?:#[0-9a-f]{3,8}|[a-z]{3,20}|(?:rgb|hsl)a?\([\d\s.,%/]*\))\Z"
_STYLES = {name: re.compile(pattern, re.I) for name, pattern in {
    "color": _COLOUR, "background-color": _COLOUR,
    "font-weight": r"\A(?:normal|bold|bolder|lighter|[1-9]00)\Z",
    "font-style": r"\A(?:normal|italic|oblique)\Z",
    "text-decoration": r"\A(?:none|underline|overline|line-through)(?:\s+(?:underline|overline|line-through))*\Z",
    "text-align": r"\A(?:left|right|center|justify|start|end)\Z",
    "padding": _LENGTHS, "padding-left": _LENGTHS, "padding-right": _LENGTHS, "padding-top": _LENGTHS,
    "padding-bottom": _LENGTHS, "border-spacing": _LENGTHS, "border-collapse": r"\A(?:collapse|separate)\Z",
    "object-fit": r"\A(?:fill|contain|cover|none|scale-down)\Z",
}.items()}
_DATA_SRC = {
    "img": re.compile(r"data:image/(png|jpeg|gif);base64,[A-Za-z0-9+/=\s]*\Z", re.I),
    "source": re.compile(r"data:video/(mp4|webm|ogg);base64,[A-Za-z0-9+/=\s]*\Z", re.I),
    "video": re.compile(r"data:video/(mp4|webm|ogg);base64,[A-Za-z0-9+/=\s]*\Z", re.I),
}
_LINK = re.compile(r"(https?:|mailto:|#|[^:/?#]*([/?#]|\Z))", re.I)  # web, mail, fragment or relative
_ID_PREFIX = "user-content-"
#: Attributes the last :func:`clean_html` call dropped on top of the sanitizer's own report.
_DROPPED: contextvars.ContextVar[list | None] = contextvars.ContextVar("labkit_pages_dropped", default=None)


def _drop(tag: str, name: str) -> None:
    dropped = _DROPPED.get()
    if dropped is not None:
        dropped.append((tag, name))


def _attribute(tag: str, name: str, value: str):
    """Second look at each attribute the allowlist kept: media only as ``data:`` URIs of the
    listed types, links only to the web, mail or a fragment, fragments matching the prefixed ids."""
    keep = value
    if name == "src":
        pattern = _DATA_SRC.get(tag)
        keep = value if pattern is not None and pattern.match(value.strip()) else None
    elif name == "href":
        v = value.strip()
        if not _LINK.match(v):
            keep = None
        elif v.startswith("#") and not v.startswith("#" + _ID_PREFIX):
            keep = "#" + _ID_PREFIX + v[1:]  # the ids are prefixed (isolate_named_props)
    if keep is None:
        _drop(tag, name)
    return keep


def _style_seen(tag: str, name: str, value: str) -> bool:
    """Each attribute as written, before the sanitizer filters it: a ``style`` holding a declaration
    the allowlist does not keep is reported (the sanitizer drops it; only the report is made here)."""
    if name.lower() == "style":
        for declaration in value.split(";"):
            prop, _, v = declaration.partition(":")
            prop, v = prop.strip().lower(), v.strip()
            if (prop or v) and not (prop in _STYLES and _STYLES[prop].match(v)):
                _drop(tag, "style")
                break
    return True


_POLICY = Policy(
    tags=_TAGS, attributes=_ATTRIBUTES, attribute_values=_VALUES,   # classes and align: listed values only
    url_schemes=frozenset({"http", "https", "mailto", "data"}),
    on_disallowed_tag=OnDisallowed.ESCAPE,      # what the student wrote still shows, as text
    remove_with_content=frozenset({"style"}),   # a stylesheet's text would only be noise
    strip_comments=True, attribute_filter=_attribute, attribute_predicate=_style_seen,
    css_properties=frozenset(_STYLES), allowed_styles={"*": {k: [v] for k, v in _STYLES.items()}},
    isolate_named_props=True,                   # ids cannot clobber the page's own (formgrader inputs)
    add_link_rel=frozenset({"noopener", "noreferrer", "nofollow"}),
    allow_svg=False, allow_mathml=False,
)
_SANITIZER = Sanitizer(_POLICY)


def _report(markup: str) -> tuple[str, list]:
    token = _DROPPED.set([])
    try:
        clean, removed = _SANITIZER.sanitize_report(markup)
        return clean, list(removed) + _DROPPED.get()
    finally:
        _DROPPED.reset(token)


def clean_html(markup) -> str:
    """``markup`` (an HTML fragment, any untrusted string) with nothing active left.

    Allowed: formatting, tables, lists, headings, links to ``http(s):``/``mailto:``/fragments,
    ``<img>`` with a ``data:image/png|jpeg|gif`` source and ``<video>``/``<source>`` with a
    ``data:video/mp4|webm|ogg`` source, inline styles for text, colour and table spacing only,
    and of the classes only those of nbconvert's code highlighting and heading anchors: nothing
    a submission writes can move, size, stack or hide an element over the page.
    Any other tag is shown escaped, as text (``<style>`` is dropped with its content); event
    handlers, ``javascript:`` and external media URLs, ``<svg>``, ``<math>``, ``<iframe>``,
    ``<meta>``, ``<base>``, forms and comments never survive; ids get a ``user-content-`` prefix.
    Idempotent. Also the pages' ``clean_html`` Jinja filter.
    """
    if markup is None:
        return ""
    if isinstance(markup, bytes):
        markup = markup.decode("utf-8", "replace")
    return _report(str(markup))[0]


# --------------------------------------------------------------------------- markdown

_FORMAT_ONLY = re.compile(r"\n(?=[ \t]*\n)")


def render_markdown(source: str, attachments: dict | None = None) -> str:
    """Markdown to HTML the way nbconvert's pages do it (math kept as text for MathJax); not sanitized."""
    # heavy: nbconvert takes 1-2 s to import; only rendering markdown needs it, clean_html does not
    from nbconvert.filters.markdown_mistune import IPythonRenderer, MarkdownWithMath

    renderer = IPythonRenderer(escape=False, attachments=attachments or {}, embed_images=False)
    return MarkdownWithMath(renderer=renderer).render(source)


def safe_markdown(source: str, attachments: dict | None = None) -> str:
    """Markdown text that renders inert everywhere: ``source`` itself when nothing in its
    rendering is active, else its sanitized rendering as one HTML block.

    The rendering is nbconvert's (the pages' own); when the sanitizer drops nothing from it the
    source is returned unchanged, so ordinary answers, math with ``<`` and code keep their
    markdown. Otherwise the result is ``<div class="labkit-sanitized">...</div>`` holding
    :func:`clean_html` of the rendering, with blank lines written as ``&#10;`` so that every
    markdown reader (nbconvert's mistune, JupyterLab's marked) reads it as a single HTML block;
    math stays as ``$...$`` text, which MathJax typesets in the page. Idempotent.
    """
    if not isinstance(source, str):
        source = "".join(source) if isinstance(source, list) else str(source)
    try:
        rendered = render_markdown(source, attachments)
    except Exception:  # e.g. a reference to a missing attachment: show the text, escaped
        rendered = f"<pre>{html.escape(source)}</pre>"
        clean = rendered
    else:
        clean, removed = _report(rendered)
        if not removed:
            return source
    return '<div class="labkit-sanitized">\n' + _FORMAT_ONLY.sub("&#10;", clean.strip()) + "\n</div>\n"


# --------------------------------------------------------------------------- outputs and cells

_B64 = re.compile(r"[A-Za-z0-9+/=\s]*\Z")
_WORD = re.compile(r"[\w.+-]{1,100}\Z")
_CELL_ID = re.compile(r"[a-zA-Z0-9_-]{1,64}\Z")
#: Cell metadata with which a reader (JupyterLab, classic Notebook's extensions) folds away a
#: cell's source or outputs: the grader sees every cell whole.
_HIDING = ("collapsed", "hide_input", "hide_output")
_HIDING_JUPYTER = ("source_hidden", "outputs_hidden")


def _text(value) -> str:
    if isinstance(value, list):
        return "".join(str(v) for v in value)
    return value if isinstance(value, str) else str(value)


def _is_base64(value: str) -> bool:
    if not _B64.match(value):
        return False
    try:
        base64.b64decode("".join(value.split()), validate=True)
    except (binascii.Error, ValueError):
        return False
    return True


def _count(value):
    return value if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 10**9 else None


def _size(value):
    if isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return int(number) if 0 < number < 100000 else None


def _image_metadata(meta) -> dict:
    out = {}
    if not isinstance(meta, dict):
        return out
    for key in ("width", "height"):
        if key in meta and _size(meta[key]) is not None:
            out[key] = _size(meta[key])
    if isinstance(meta.get("unconfined"), bool):
        out["unconfined"] = meta["unconfined"]
    if isinstance(meta.get("alt"), str):
        out["alt"] = meta["alt"][:1000]
    if meta.get("needs_background") in ("light", "dark"):
        out["needs_background"] = meta["needs_background"]
    return out


def clean_output(output) -> NotebookNode | None:
    """A fresh, inert copy of one code-cell output, or None for an unknown output type.

    Only the fields nbformat defines are copied, each checked (a kernel can send anything).
    Display data: see the module docstring; a ``text/plain`` note names what was dropped when
    no textual form is left, so the grader sees that something was there.
    """
    if not isinstance(output, dict):
        return None
    kind = output.get("output_type")
    if kind == "stream":
        name = output.get("name") if output.get("name") in ("stdout", "stderr") else "stdout"
        return new_output("stream", name=name, text=_text(output.get("text", "")))
    if kind == "error":
        tb = output.get("traceback") or []
        return new_output("error", ename=_text(output.get("ename", "")), evalue=_text(output.get("evalue", "")),
                          traceback=[_text(line) for line in tb] if isinstance(tb, list) else [_text(tb)])
    if kind not in ("display_data", "execute_result"):
        return None
    data, dropped = {}, []
    raw = output.get("data") if isinstance(output.get("data"), dict) else {}
    for mime, value in raw.items():
        if mime in RASTER:
            value = _text(value)
            if _is_base64(value):
                data[mime] = value
            else:
                dropped.append(mime)
        elif mime in ("text/plain", "text/latex"):
            data[mime] = _text(value)
        elif mime == "application/json":
            try:
                data[mime] = json.loads(json.dumps(value))
            except (TypeError, ValueError):
                dropped.append(mime)
        elif mime == "text/html":
            data[mime] = clean_html(_text(value))
        elif mime == "text/markdown":
            data[mime] = safe_markdown(_text(value))
        else:
            dropped.append(str(mime))
    if dropped and not any(m in data for m in ("text/plain", "text/html", "text/markdown")):
        data["text/plain"] = f"[not shown: {', '.join(sorted(dropped))} output (active or unknown content)]"
    meta = output.get("metadata") if isinstance(output.get("metadata"), dict) else {}
    metadata = {m: _image_metadata(meta[m]) for m in RASTER if m in data and m in meta}
    metadata = {m: v for m, v in metadata.items() if v}
    if kind == "execute_result":
        return new_output(kind, data=data, metadata=metadata, execution_count=_count(output.get("execution_count")))
    return new_output(kind, data=data, metadata=metadata)


def _attachments(attachments) -> tuple[dict, dict]:
    """(what markdown renders with, what the cell keeps): raster images only, where there are any."""
    render, keep = {}, {}
    if not isinstance(attachments, dict):
        return render, keep
    for name, bundle in attachments.items():
        if not isinstance(bundle, dict):
            continue
        raster = {m: _text(v) for m, v in bundle.items() if m in RASTER and _is_base64(_text(v))}
        if raster:
            render[name] = keep[name] = raster
        else:
            render[name] = {m: _text(v) for m, v in bundle.items()}  # renders, and is then dropped
    return render, keep


def clean_cell(cell) -> NotebookNode:
    """``cell`` made inert in place (and returned): outputs, markdown, raw HTML, attachments,
    execution count, id and tags; the metadata that folds away its source or outputs
    (``jupyter.source_hidden``, ``jupyter.outputs_hidden``, ``collapsed``, ``hide_input``,
    ``hide_output``) is removed. Code sources are left alone: every reader shows them as
    highlighted, escaped text."""
    kind = cell.get("cell_type")
    if kind == "code":
        cell["outputs"] = [o for o in (clean_output(o) for o in cell.get("outputs") or []) if o is not None]
        cell["execution_count"] = _count(cell.get("execution_count"))
    elif kind == "markdown":
        render, keep = _attachments(cell.get("attachments"))
        cell["source"] = safe_markdown(_text(cell.get("source", "")), render)
        if "attachments" in cell:
            if keep:
                cell["attachments"] = keep
            else:
                del cell["attachments"]
    else:  # raw (shown verbatim by nbconvert's HTML when its format is HTML) and anything unknown
        if kind != "raw":
            cell["cell_type"] = "raw"
            for key in ("outputs", "execution_count"):
                cell.pop(key, None)
        cell["source"] = clean_html(_text(cell.get("source", "")))
        cell.pop("attachments", None)
    if "id" in cell and not (isinstance(cell["id"], str) and _CELL_ID.match(cell["id"])):
        cell["id"] = hashlib.sha1(repr(cell["id"]).encode()).hexdigest()[:12]
    meta = cell.get("metadata")
    if isinstance(meta, dict):
        if "tags" in meta:
            tags = meta["tags"] if isinstance(meta["tags"], list) else []
            meta["tags"] = [t for t in tags if isinstance(t, str) and _WORD.match(t)]
        for key in _HIDING:
            meta.pop(key, None)
        if "jupyter" in meta:
            shown = meta["jupyter"] if isinstance(meta["jupyter"], dict) else {}
            for key in _HIDING_JUPYTER:
                shown.pop(key, None)
            if shown:
                meta["jupyter"] = shown
            else:
                del meta["jupyter"]
    return cell


def clean_notebook(nb) -> NotebookNode:
    """Every cell through :func:`clean_cell`; the saved widget state (``metadata.widgets``, which
    the pages would turn into live widgets) removed; ``language_info`` reduced to plain names."""
    for cell in nb.get("cells", []):
        clean_cell(cell)
    meta = nb.get("metadata")
    if isinstance(meta, dict):
        meta.pop("widgets", None)
        info = meta.get("language_info")
        if isinstance(info, dict):
            safe = {}
            for k, v in info.items():
                if isinstance(v, str) and _WORD.match(v):
                    safe[k] = v
                elif k == "codemirror_mode" and isinstance(v, dict):
                    mode = {a: b for a, b in v.items() if (isinstance(b, str) and _WORD.match(b)) or _count(b) is not None}
                    safe[k] = mode
            meta["language_info"] = safe
        if "title" in meta and not isinstance(meta["title"], str):
            del meta["title"]
    return nb
