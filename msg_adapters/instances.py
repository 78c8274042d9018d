"""sensor_msgs/Image of instance ids (a segmenter's output) -> an (H, W) int32 id map.

Accepted encodings: ``mono8`` / ``8UC1``, ``mono16`` / ``16UC1`` and ``32SC1``; 0 (and negative
``32SC1`` values, e.g. -1 for "unlabelled") means no object. Ids above 65535 are rejected: the
node republishes the ids it used on a 16UC1 ``segmentation`` image.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from msg_adapters.errors import MessageContentError
from msg_adapters.image import image_to_array, lookup_encoding

INSTANCE_ENCODINGS: tuple[str, ...] = ('mono8', '8UC1', 'mono16', '16UC1', '32SC1')
MAX_INSTANCE_ID = int(np.iinfo(np.uint16).max)


def image_to_instances(msg: Any) -> np.ndarray:
    """The message's ids as a new (H, W) int32 array, values <= 0 set to 0.

    Raises:
        UnsupportedEncodingError: an encoding outside ``INSTANCE_ENCODINGS`` (reason
            ``unsupported_encoding``).
        MessageSizeError: a buffer that does not match the header (see ``image_to_array``).
        MessageContentError: an id above 65535 (reason ``instance_id_out_of_range``).
    """
    lookup_encoding(msg.encoding, INSTANCE_ENCODINGS)
    ids = np.maximum(image_to_array(msg).astype(np.int32), 0)
    if ids.size and int(ids.max()) > MAX_INSTANCE_ID:
        raise MessageContentError(
            f'instance ids must be <= {MAX_INSTANCE_ID}, got {int(ids.max())}',
            reason='instance_id_out_of_range',
        )
    return ids
