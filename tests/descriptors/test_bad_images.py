"""Images a descriptor cannot describe: one-line DescriptorErrors, never a cv2 error or NaNs."""

from __future__ import annotations

import numpy as np
import pytest

from topolog.descriptors.bubble import BubbleSpace
from topolog.descriptors.gist import PanoramicGist, panoramic_gist
from topolog.errors import DescriptorError


@pytest.mark.parametrize("shape", [(0, 0), (0, 5), (5, 0)])
def test_an_empty_image_is_refused(shape: tuple[int, int]) -> None:
    with pytest.raises(DescriptorError, match="non-empty"):
        PanoramicGist().compute(np.zeros(shape, np.uint8))
    with pytest.raises(DescriptorError, match="non-empty"):
        BubbleSpace().compute(np.zeros(shape, np.uint8))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_one_non_finite_pixel_is_refused_not_spread_into_every_value(bad: float) -> None:
    image = np.random.default_rng(0).random((64, 128)).astype(np.float32)
    assert np.isfinite(panoramic_gist(image)).all()
    image[10, 20] = bad
    with pytest.raises(DescriptorError, match="finite pixel values"):
        panoramic_gist(image)


def test_depth_in_millimetres_is_refused_not_read_as_metres() -> None:
    image = np.zeros((32, 64, 3), np.uint8)
    with pytest.raises(DescriptorError, match="float metres, got dtype uint16"):
        BubbleSpace().compute(image, depth=np.full((32, 64), 1500, np.uint16))
    with pytest.raises(DescriptorError, match="got list"):
        BubbleSpace().compute(image, depth=[[1.5]])  # type: ignore[arg-type]
    BubbleSpace().compute(image, depth=np.full((32, 64), 1.5, np.float32))
