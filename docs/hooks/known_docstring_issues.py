"""MkDocs hook: known docstring problems in files that are being fixed elsewhere.

griffe warns (and ``mkdocs build --strict`` fails) on numpy-style docstrings it cannot
parse. The files listed in ``KNOWN`` have such problems, recorded with their reason; their
warnings are downgraded to INFO (still printed by ``mkdocs build -v``) so that every *other*
docstring warning still fails the strict build. Remove an entry as soon as its file is fixed:
``tests/test_docs_site.py`` fails when an entry no longer matches any warning.
"""

from __future__ import annotations

import logging

#: file (as griffe prints it) -> what is wrong there
KNOWN: dict[str, str] = {
    "src/hmas/interop/mcap_log.py": "prose after the Parameters sections of McapLogger, "
    "log_landing_run ('Returns the message count' is not a Returns section) and "
    "log_formation_run",
    "src/hmas/interop/mujoco_tilting.py": "prose after the Parameters section of "
    "MujocoTiltingPlant",
}

#: warnings downgraded in this build, per file (read by tests/test_docs_site.py via the log)
SEEN: dict[str, int] = {}


class _Downgrade(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno == logging.WARNING:
            msg = record.getMessage()
            for path in KNOWN:
                if path in msg:
                    SEEN[path] = SEEN.get(path, 0) + 1
                    record.levelno, record.levelname = logging.INFO, "INFO"
                    record.msg, record.args = f"known docstring issue (downgraded): {msg}", ()
                    break
        return True


_FILTER = _Downgrade()


def on_startup(command, dirty):  # noqa: ARG001 - mkdocs hook API
    for name in ("mkdocs.plugins.griffe", "griffe"):
        logger = logging.getLogger(name)
        if _FILTER not in logger.filters:
            logger.addFilter(_FILTER)


def on_post_build(config):  # noqa: ARG001 - mkdocs hook API
    unused = sorted(set(KNOWN) - set(SEEN))
    if unused:
        logging.getLogger("mkdocs.hooks.known_docstring_issues").warning(
            "docs/hooks/known_docstring_issues.py: no griffe warning left for %s; remove "
            "the entry", ", ".join(unused))
