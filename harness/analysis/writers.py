"""The report's writer: one document model rendered as Markdown and as self-contained HTML; safe file names."""
from __future__ import annotations

import base64
import html
import re
from pathlib import Path
from typing import Sequence




class Doc:
    """A small document model rendered as Markdown and as self-contained HTML (images embedded)."""

    def __init__(self) -> None:
        self.blocks: list[tuple] = []

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def ul(self, items: Sequence[str]) -> None:
        self.blocks.append(("ul", list(items)))

    def table(self, header: Sequence[str], rows: Sequence[Sequence[str]], right: Sequence[int] = ()) -> None:
        self.blocks.append(("table", list(header), [list(r) for r in rows], set(right)))

    def img(self, file: str, alt: str) -> None:
        self.blocks.append(("img", file, alt))

    def code(self, text: str) -> None:
        self.blocks.append(("code", text))

    def markdown(self) -> str:
        out: list[str] = []
        for b in self.blocks:
            kind = b[0]
            if kind == "h":
                out.append("#" * b[1] + " " + b[2])
            elif kind == "p":
                out.append(b[1])
            elif kind == "ul":
                out.append("\n".join(f"* {x}" for x in b[1]))
            elif kind == "table":
                header, rows, right = b[1], b[2], b[3]
                esc = [[v.replace("|", "\\|") for v in r] for r in [header] + rows]
                lines = ["| " + " | ".join(esc[0]) + " |",
                         "| " + " | ".join("---:" if i in right else "---" for i in range(len(header))) + " |"]
                lines += ["| " + " | ".join(r) + " |" for r in esc[1:]]
                out.append("\n".join(lines))
            elif kind == "img":
                out.append(f"![{b[2]}]({b[1]})")
            elif kind == "code":
                out.append("```\n" + b[1].rstrip("\n") + "\n```")
        return "\n\n".join(out) + "\n"

    @staticmethod
    def _inline(text: str) -> str:
        t = html.escape(text, quote=False)
        t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
        t = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)
        return t

    def html(self, folder: Path, title: str) -> str:
        parts = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>", f"<title>{html.escape(title)}</title>",
                 "<style>body{font-family:-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1150px;"
                 "margin:2em auto;padding:0 1em;color:#222;line-height:1.45}"
                 "table{border-collapse:collapse;margin:0.8em 0;font-size:0.9em}"
                 "th,td{border:1px solid #ccc;padding:3px 8px}th{background:#f3f3f3}td.r{text-align:right}"
                 "img{max-width:100%;border:1px solid #eee}code,pre{background:#f6f6f6;font-size:0.9em}"
                 "pre{padding:0.6em;overflow-x:auto}h1,h2,h3{margin-top:1.4em}</style></head><body>"]
        for b in self.blocks:
            kind = b[0]
            if kind == "h":
                parts.append(f"<h{b[1]}>{self._inline(b[2])}</h{b[1]}>")
            elif kind == "p":
                parts.append(f"<p>{self._inline(b[1])}</p>")
            elif kind == "ul":
                parts.append("<ul>" + "".join(f"<li>{self._inline(x)}</li>" for x in b[1]) + "</ul>")
            elif kind == "table":
                header, rows, right = b[1], b[2], b[3]
                h = "".join(f"<th>{self._inline(v)}</th>" for v in header)
                body = "".join("<tr>" + "".join(f"<td class='r'>{self._inline(v)}</td>" if i in right
                                                else f"<td>{self._inline(v)}</td>" for i, v in enumerate(r)) + "</tr>"
                               for r in rows)
                parts.append(f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>")
            elif kind == "img":
                data = base64.b64encode((folder / b[1]).read_bytes()).decode("ascii")
                parts.append(f"<figure><img alt='{html.escape(b[2])}' src='data:image/png;base64,{data}'>"
                             f"<figcaption>{self._inline(b[2])}</figcaption></figure>")
            elif kind == "code":
                parts.append(f"<pre>{html.escape(b[1])}</pre>")
        parts.append("</body></html>")
        return "\n".join(parts) + "\n"


def safe_name(label: str) -> str:
    """A label made safe as a file name (letters, digits, dot, dash, underscore)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "-", label).strip("-") or "x"
