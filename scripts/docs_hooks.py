"""MkDocs hook: check the links from a docs page to files of the repository outside ``docs/``.

MkDocs checks links between the pages of ``docs/`` (``validation:`` in ``mkdocs.yml``) but
reports any link that leaves ``docs/`` as not found, such as ``docs/schema.md``'s link to
``../simgen/core/schema.py``. This hook checks such a link against the repository instead:
a target that is not a file or folder of the repository is a warning (an error with
``mkdocs build --strict``). A link that resolves is rewritten to the file on the repository's
host when ``repo_url`` is set, and to the plain link text otherwise.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

log = logging.getLogger("mkdocs.hooks.docs_hooks")

#: A Markdown link or image: ``[text](target)``.
LINK = re.compile(r"(!?)\[([^\]]*)\]\(([^)\s]+)\)")
#: A fenced code block, left as it is.
FENCE = re.compile(r"^```.*?^```", re.S | re.M)
#: A URL scheme (``https:``, ``mailto:``).
SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*:")


def on_page_markdown(markdown: str, page, config, files) -> str:
    """Rewrite the page's links that leave ``docs/``; warn on those that lead nowhere."""
    docs = Path(config["docs_dir"]).resolve()
    root = docs.parent
    here = (docs / page.file.src_path).parent
    repo = (config.get("repo_url") or "").rstrip("/")

    def link(m: re.Match) -> str:
        bang, text, target = m.groups()
        if SCHEME.match(target) or target.startswith(("#", "/")):
            return m.group(0)
        path = target.partition("#")[0]
        if not path:
            return m.group(0)
        resolved = (here / path).resolve()
        if resolved.is_relative_to(docs):
            return m.group(0)  # a page or file of the site: MkDocs checks it
        if not resolved.is_relative_to(root) or not resolved.exists():
            log.warning("Doc file '%s' contains a link '%s', which is not a file of the "
                        "repository.", page.file.src_path, target)
            return m.group(0)
        if bang:
            log.warning("Doc file '%s' shows '%s', which lies outside docs/: move the "
                        "picture into docs/.", page.file.src_path, target)
            return m.group(0)
        if repo:
            return f"[{text}]({repo}/blob/main/{resolved.relative_to(root).as_posix()})"
        return text

    out, last = [], 0
    for fence in FENCE.finditer(markdown):
        out += [LINK.sub(link, markdown[last:fence.start()]), fence.group(0)]
        last = fence.end()
    out.append(LINK.sub(link, markdown[last:]))
    return "".join(out)
