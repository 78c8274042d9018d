"""Instance-id images -> id maps: the accepted encodings, 'no object' values, refused ids."""

from __future__ import annotations

import numpy as np
import pytest

from msg_adapters.errors import MessageContentError, UnsupportedEncodingError
from msg_adapters.image import array_to_image
from msg_adapters.instances import image_to_instances


@pytest.mark.parametrize(
    ('encoding', 'dtype'), [('mono8', np.uint8), ('16UC1', np.uint16), ('32SC1', np.int32)]
)
def test_ids_round_trip_for_every_accepted_encoding(encoding: str, dtype: type) -> None:
    ids = np.arange(12, dtype=dtype).reshape(3, 4)
    out = image_to_instances(array_to_image(ids, encoding))
    assert out.dtype == np.int32 and out.flags.writeable
    np.testing.assert_array_equal(out, ids)


def test_negative_ids_mean_no_object() -> None:
    ids = np.array([[-1, 0, 5]], dtype=np.int32)
    np.testing.assert_array_equal(image_to_instances(array_to_image(ids, '32SC1')), [[0, 0, 5]])


def test_ids_beyond_16_bits_and_float_images_are_refused() -> None:
    with pytest.raises(MessageContentError, match='<= 65535, got 70000') as error:
        image_to_instances(array_to_image(np.array([[70_000]], np.int32), '32SC1'))
    assert error.value.reason == 'instance_id_out_of_range'
    with pytest.raises(UnsupportedEncodingError, match='32FC1'):
        image_to_instances(array_to_image(np.zeros((2, 2), np.float32), '32FC1'))
