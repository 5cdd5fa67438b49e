"""A bundle's compressed tables inflate no further than their declared shape (zlib bombs).

``decode_table`` inflated a ``zlib-int32`` table in one ``zlib.decompress``: a bundle whose
4 KiB table carries 256 MiB of zeros made every loader allocate all of it.  Now it inflates
at most the declared size and refuses the rest in one line naming the field.
"""
import base64
import json
import tracemalloc
import zlib

import numpy as np
import pytest

from rsr_ros.apps.cli import main as rsr
from rsr_ros.bundle import format as bundles
from rsr_ros.errors import BundleError

#: What the crafted table really inflates to (bytes of zeros).
BOMB_BYTES = 256 * 1024 * 1024
#: Pieces the bomb is compressed in (no test holds it whole).
PIECE_BYTES = 1024 * 1024
#: Most a refused decode may allocate (bytes): the declared table and zlib's buffers.
DECODE_BUDGET_BYTES = 16 * 1024 * 1024


def bomb(size: int = BOMB_BYTES) -> str:
    """base64 of zlib data that inflates to ``size`` zero bytes."""
    z = zlib.compressobj(9)
    zero = bytes(PIECE_BYTES)
    data = b''.join(z.compress(zero) for _ in range(size // PIECE_BYTES)) + z.flush()
    return base64.b64encode(data).decode('ascii')


def table(shape, data: str) -> dict:
    return {'encoding': 'zlib-int32', 'shape': list(shape), 'data': data}


def test_a_table_roundtrips_compressed():
    arr = np.arange(3 * 100_000, dtype=np.int32).reshape(3, 1000, 100) % 7 - 1
    enc = bundles.encode_table(arr)
    assert isinstance(enc, dict)
    assert np.array_equal(bundles.decode_table(enc, 'strategies[0].action'), arr)


def test_a_zlib_bomb_is_refused_at_its_declared_size():
    obj = table([1, 1024, 1], bomb())              # declares 4 KiB, inflates to 256 MiB
    tracemalloc.start()
    try:
        with pytest.raises(BundleError) as info:
            bundles.decode_table(obj, 'strategies[1].action')
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    text = str(info.value)
    assert text.startswith('strategies[1].action: ') and 'beyond its declared shape' in text
    assert len(text.splitlines()) == 1
    assert peak < DECODE_BUDGET_BYTES, peak


@pytest.mark.parametrize('shape, data, needle', [
    ([1, 2, 3], base64.b64encode(zlib.compress(bytes(8))).decode(), 'inflates to 8 bytes'),
    ([1, 2, 3], base64.b64encode(zlib.compress(bytes(24))[:-6]).decode(), 'truncated'),
    ([1, 2], base64.b64encode(zlib.compress(bytes(8))).decode(), 'shape must be 3'),
    ([1, -2, 3], '', 'shape must be 3'),
    ([1, True, 3], '', 'shape must be 3'),
    ([10 ** 6, 10 ** 6, 3], '', 'more than'),
    ([0, 2, 3], base64.b64encode(zlib.compress(bytes(4))).decode(), 'beyond its declared'),
    ([1, 2, 3], 'not base64 !', 'corrupt compressed table'),
    ([1, 2, 3], base64.b64encode(b'not zlib at all').decode(), 'corrupt compressed table'),
])
def test_a_lying_table_is_one_line_naming_the_field(shape, data, needle):
    with pytest.raises(BundleError) as info:
        bundles.decode_table(table(shape, data), 'recovery.next_memory')
    text = str(info.value)
    assert text.startswith('recovery.next_memory: ') and needle in text, text
    assert len(text.splitlines()) == 1


def test_a_bundle_carrying_a_bomb_exits_2_naming_the_strategy(tmp_path, capsys):
    path = bundles.default_path('service_robot_robust')
    data = json.load(open(path, encoding='utf-8'))
    action = data['strategies'][0]['action']
    assert action['encoding'] == 'zlib-int32'
    declared = int(np.prod(action['shape'])) * bundles.TABLE_ITEM_BYTES
    action['data'] = bomb(declared + BOMB_BYTES // 4)
    out = tmp_path / 'bundle.json'
    out.write_text(json.dumps(data))
    with pytest.raises(BundleError, match=r'strategies\[0\]\.action: compressed table '
                                          r'inflates beyond'):
        bundles.load(str(out))
    assert rsr(['table', '--no-exact', '--bundle', str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'strategies[0].action' in err, err
