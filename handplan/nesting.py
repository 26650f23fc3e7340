"""How deep a TOML text nests, measured on the text before it is parsed.

Python's TOML parser recurses into nested arrays and inline tables (1000 levels raise RecursionError)
and takes minutes on a header of 100,000 dotted keys; a scenario needs four or five levels. So the text
is measured first, cheaply (one regular-expression pass; strings and comments skipped):
:func:`toml_nesting` gives, for the deepest place, the number of dotted key parts of its table header
and key, plus the arrays and inline tables (and their keys' parts) open around it. This over-counts a
little (a value's own key part is counted), never under-counts.
"""

from __future__ import annotations

import re

_TOKEN = re.compile(r'"""(?:[^\\]|\\.)*?"""|\'\'\'.*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*'
                    r'|[\[\]{}=,.\n]', re.DOTALL)


def toml_nesting(text: str) -> tuple[int, int]:
    """``(depth, line)``: the deepest nesting in a TOML text and the (1-based) line where it is."""
    deepest, where, line = 0, 1, 1
    header = 0                         # dotted parts of the current [table] / [[array]] header
    stack: list[tuple[str, int]] = []  # open inline arrays "[" and tables "{", with the key parts outside them
    key_parts = 0                      # dotted parts of the key path being written (this line)
    in_key, in_header, at_line_start = True, False, True

    def reach(depth: int) -> None:
        nonlocal deepest, where
        if depth > deepest:
            deepest, where = depth, line

    for m in _TOKEN.finditer(text):
        tok = m.group()
        if tok == "\n":
            line += 1
            if not stack:
                key_parts, in_key, at_line_start = 0, True, True
            continue
        line += tok.count("\n")  # a multi-line string
        first, at_line_start = at_line_start, False
        if in_header:
            if tok == ".":
                header += 1
            elif tok == "]":
                in_header = False
                reach(header)
            continue
        if tok == "[" and first and not stack:
            in_header, header = True, 1
        elif tok in ("[", "{"):
            stack.append((tok, key_parts))
            in_key = tok == "{"
            reach(header + key_parts + len(stack))
        elif tok in ("]", "}"):
            if stack:
                key_parts = stack.pop()[1]
            in_key = False
        elif tok == "=":
            in_key = False
            key_parts += 1
            reach(header + key_parts + len(stack))
        elif tok == "," and stack and stack[-1][0] == "{":
            in_key, key_parts = True, stack[-1][1]
        elif tok == "." and in_key:
            key_parts += 1
    return deepest, where


__all__ = ["toml_nesting"]
