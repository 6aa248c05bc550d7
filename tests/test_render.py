"""render.write_video from synthetic frames (no MuJoCo rendering): GIF and MP4 by extension, others refused."""

import numpy as np
import pytest

from mjx_capture import render

imageio = pytest.importorskip("imageio.v2")

H, W, N = 24, 40, 5


def frames():
  """N distinct frames: a bar that moves right on a colour that changes, so no two are equal."""
  out = []
  for i in range(N):
    f = np.zeros((H, W, 3), np.uint8)
    f[..., 0] = 40 * i
    f[:, 8 * i:8 * i + 8, 1] = 255
    out.append(f)
  return out


def test_gif_is_animated_and_loops(tmp_path):
  path = str(tmp_path / "episode.gif")
  render.write_video(frames(), path, fps=20)
  back = imageio.mimread(path)
  assert len(back) == N
  assert all(f.shape[:2] == (H, W) for f in back)
  assert not np.array_equal(back[0], back[-1])
  from PIL import Image

  with Image.open(path) as im:
    assert im.format == "GIF" and im.n_frames == N
    assert im.info["loop"] == 0 and im.info["duration"] == 50  # ms per frame at 20 fps


def test_mp4(tmp_path):
  pytest.importorskip("imageio_ffmpeg")
  path = tmp_path / "episode.mp4"
  render.write_video(frames(), str(path))
  assert path.stat().st_size > 0
  assert path.read_bytes()[4:8] == b"ftyp"  # an MP4 container


@pytest.mark.parametrize("name", ["episode.avi", "episode.webm", "episode"])
def test_other_extensions_are_refused(tmp_path, name):
  path = tmp_path / name
  with pytest.raises(ValueError, match=r"supported: \.mp4, \.gif"):
    render.write_video(frames(), str(path))
  assert not path.exists()


def test_no_frames_is_refused(tmp_path):
  with pytest.raises(ValueError, match="no frames"):
    render.write_video([], str(tmp_path / "empty.gif"))
