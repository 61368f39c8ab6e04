"""The mode videos, embedded in the page as base64 (MP4/H.264, and WebM/VP9 where it was encoded)."""

from __future__ import annotations

import base64

from engsim.report.html.page import paragraph

__all__ = ["videos_html"]


def videos_html(videos, options) -> tuple:
    """``(html, bytes)``: every mode's video of ``videos`` (:class:`engsim.report.html.results.ModeVideo`, in
    mode order) as a ``<video>`` with its sources inline, under a line that says their size; ``bytes`` the
    videos' encoded size (before base64).  ``options``: the report's (the videos' size, rate, cycles)."""
    total = sum(v.size for v in videos)
    o = []
    for v in videos:
        src = "".join(f'<source type="{t}" src="data:{t};base64,{base64.b64encode(b).decode("ascii")}">'
                      for t, b in v.sources)
        kinds = " + ".join(("MP4/H.264" if t == "video/mp4" else "WebM/VP9") + f" {len(b) / 1024:.0f} KiB"
                           for t, b in v.sources)
        o.append(f"<figure><video id=mode-video-{v.mode} controls autoplay muted loop playsinline preload=auto "
                 f"width={options.video_width} height={options.video_height}>{src}</video>"
                 f"<figcaption>Mode {v.mode} ({kinds})</figcaption></figure>")
    head = paragraph(f"{len(videos)} mode videos, {options.video_width}x{options.video_height} at "
                     f"{options.video_fps} fps, {options.video_cycles:g} cycles each, embedded in this file: "
                     f"{total / 2**20:.2f} MiB of video ({total * 4 / 3 / 2**20:.2f} MiB as base64)"
                     + (", each as MP4/H.264 and WebM/VP9 (the browser plays the first it can)." if options.webm else
                        " (MP4/H.264; a browser without H.264 needs engsim report --webm)."))
    return head + "<div class=videos>" + "\n".join(o) + "</div>", total
