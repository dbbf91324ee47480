"""Run the README's Python example (its first ``python`` block) from the checkout's root.

    python scripts/readme_example.py

``.ci/run`` and ``tests/test_readme.py`` run it, so that the example stays true to the API.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_example() -> str:
    """The source of the README's first ``python`` code block."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    found = re.search(r"^```python\n(.*?)^```$", text, re.MULTILINE | re.DOTALL)
    if found is None:
        raise SystemExit("README.md has no ```python block")
    return found.group(1)


if __name__ == "__main__":
    os.chdir(ROOT)
    exec(compile(readme_example(), "README.md (Python example)", "exec"), {"__name__": "__readme__"})
    sys.exit(0)
