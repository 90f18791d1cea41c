"""MP4 writing: the same frames give the same bytes in any process, for both codecs, with the keyframes asked for."""

from __future__ import annotations

import hashlib
import subprocess
import sys

import av
import numpy as np
import pytest

WRITE = """
import sys, numpy as np
from workers.video_io import encode_mp4
ramp = np.add.outer(np.arange(48), np.arange(64))[:, :, None] * 2 + np.zeros(3)
frames = [np.clip(ramp + 90 * k, 0, 255).astype(np.uint8) for k in np.linspace(0, 1, 12)]
print(encode_mp4(sys.argv[1], frames, 20, keyframe_interval=2, codec=sys.argv[2]))
"""


@pytest.mark.parametrize("codec", ["h264", "av1"])
def test_the_same_frames_give_the_same_bytes_in_two_processes(codec, tmp_path):
    digests = []
    for k in range(2):
        path = tmp_path / f"{k}.mp4"
        written = subprocess.run([sys.executable, "-c", WRITE, str(path), codec], capture_output=True, text=True)
        assert written.returncode == 0 and written.stdout.strip() == "12", written.stderr[-2000:]
        assert "Svt[info]" not in written.stderr, "SVT-AV1's banner is silenced"
        digests.append(hashlib.sha256(path.read_bytes()).hexdigest())
    assert digests[0] == digests[1]
    with av.open(str(tmp_path / "0.mp4")) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name in ({"h264"} if codec == "h264" else {"av1", "libdav1d", "libaom-av1"})
        packets = sorted((p.pts, p.is_keyframe) for p in container.demux(stream) if p.size)
        assert len(packets) == 12 and np.diff([k for k, (_, key) in enumerate(packets) if key]).max() <= 2
