"""Columnar decoding of JSON-encoded MCAP messages (the fast path of :mod:`importers.mcap_file`).

The pure-Python ``mcap`` reader builds one Python object per record and ``json.loads`` builds a
dict per message: about 10^5 messages/s. Here a decompressed chunk is scanned once by a numba
kernel that walks the record framing (MCAP spec, "Chunk" records) and a minimal JSON tokenizer
over each message payload, writing only the requested numeric leaves into a float64 matrix.

Field paths are identified by the 64-bit FNV-1a hash of their text (``a.b[2].c``), computed
incrementally while walking the document, so arbitrary key order and extra keys are fine.

Numbers are parsed as ``mantissa * 10**exponent`` with up to 19 significant digits: exact (the
classic fast path) when the mantissa is below 2**53 and |exponent| <= 22, otherwise within a
couple of ulp of the correctly rounded value, far below any sensor's resolution.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

FNV_OFFSET = np.uint64(0xCBF29CE484222325)
FNV_PRIME = np.uint64(0x100000001B3)
_MASK = (1 << 64) - 1

# status codes returned by the kernel
OK = 0
BAD_FRAMING = 1
BAD_JSON = 2

_NUMCHAR = np.zeros(256, dtype=np.bool_)
_NUMCHAR[[ord(c) for c in "0123456789.+-eE"]] = True
_POW10 = np.array([10.0**k for k in range(309)], dtype=np.float64)


def path_hash(path: str) -> int:
    """FNV-1a of a field path's UTF-8 text, as the kernel computes it while walking a document."""
    h = 0xCBF29CE484222325
    for b in path.encode():
        h ^= b
        h = (h * 0x100000001B3) & _MASK
    return h


@njit(cache=True, inline="always")
def _fnv_byte(h: np.uint64, b: np.uint8) -> np.uint64:
    return (h ^ np.uint64(b)) * FNV_PRIME


@njit(cache=True, inline="always")
def _u64(buf: np.ndarray, p: int) -> int:
    v = np.uint64(0)
    for k in range(8):
        v |= np.uint64(buf[p + k]) << np.uint64(8 * k)
    return int(v)


@njit(cache=True, inline="always")
def _u16(buf: np.ndarray, p: int) -> int:
    return int(buf[p]) | (int(buf[p + 1]) << 8)


@njit(cache=True)
def scan_records(buf: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, int]:
    """Walk the records of a decompressed chunk.

    Returns ``(n_messages, other_offsets, other_opcodes, status)``: the number of Message
    records, the byte offsets and opcodes of the Schema/Channel records (parsed in Python), and
    ``BAD_FRAMING`` with the offset of the bad record when a length runs past the end.
    """
    n = buf.size
    pos = 0
    count = 0
    offs = np.empty(64, dtype=np.int64)
    ops = np.empty(64, dtype=np.uint8)
    n_other = 0
    while pos < n:
        if pos + 9 > n:
            return count, offs[:n_other], ops[:n_other], BAD_FRAMING
        op = buf[pos]
        length = _u64(buf, pos + 1)
        end = pos + 9 + length
        if length < 0 or end > n:
            return count, offs[:n_other], ops[:n_other], BAD_FRAMING
        if op == 5:
            if length < 22:
                return count, offs[:n_other], ops[:n_other], BAD_FRAMING
            count += 1
        elif op == 3 or op == 4:
            if n_other == offs.size:
                offs2 = np.empty(offs.size * 2, dtype=np.int64)
                ops2 = np.empty(offs.size * 2, dtype=np.uint8)
                offs2[:n_other] = offs[:n_other]
                ops2[:n_other] = ops[:n_other]
                offs, ops = offs2, ops2
            offs[n_other] = pos
            ops[n_other] = op
            n_other += 1
        pos = end
    return count, offs[:n_other], ops[:n_other], OK


@njit(cache=True)
def _parse_number(buf: np.ndarray, i: int, end: int) -> tuple[float, int]:
    """Parse a JSON number at ``buf[i]``; return (value, index after it); index -1 if malformed.

    Keeps 18 significant digits (fits int64; float64 carries 15.95), the rest only shift the
    exponent.
    """
    neg = buf[i] == 45  # '-'
    if neg:
        i += 1
    mant = 0
    nd = 0  # significant digits kept (leading zeros are not significant)
    exp10 = 0
    start = i
    while i < end:
        d = int(buf[i]) - 48
        if d < 0 or d > 9:
            break
        if nd < 18:
            mant = mant * 10 + d
            nd += mant != 0
        else:
            exp10 += 1
        i += 1
    seen = i > start
    if i < end and buf[i] == 46:  # '.'
        i += 1
        fstart = i
        while i < end:
            d = int(buf[i]) - 48
            if d < 0 or d > 9:
                break
            if nd < 18:
                mant = mant * 10 + d
                nd += mant != 0
                exp10 -= 1
            i += 1
        seen = seen or i > fstart
    if not seen:
        return 0.0, -1
    if i < end and (buf[i] == 101 or buf[i] == 69):  # 'e' 'E'
        i += 1
        eneg = False
        if i < end and (buf[i] == 45 or buf[i] == 43):
            eneg = buf[i] == 45
            i += 1
        e = 0
        estart = i
        while i < end and 48 <= buf[i] <= 57:
            if e < 100000:
                e = e * 10 + int(buf[i]) - 48
            i += 1
        if i == estart:
            return 0.0, -1
        exp10 += -e if eneg else e
    v = float(mant)
    if mant == 0:
        v = 0.0
    elif exp10 >= 0:
        v = np.inf if exp10 > 308 else v * _POW10[exp10]
    else:
        k = -exp10
        if k <= 308:
            v = v / _POW10[k]
        elif k <= 616:
            v = v / _POW10[308] / _POW10[k - 308]
        else:
            v = 0.0
    return (-v if neg else v), i


@njit(cache=True)
def _skip_ws(buf: np.ndarray, i: int, end: int) -> int:
    while i < end and (buf[i] == 32 or buf[i] == 10 or buf[i] == 13 or buf[i] == 9):
        i += 1
    return i


@njit(cache=True, inline="always")
def _lookup(wanted: np.ndarray, nw: int, h: np.uint64, bloom: np.ndarray) -> int:
    if not bloom[h & np.uint64(255)]:
        return -1
    for k in range(nw):
        if wanted[k] == h:
            return k
    return -1


@njit(cache=True)
def _parse_json(
    buf: np.ndarray,
    i: int,
    end: int,
    wanted: np.ndarray,
    nw: int,
    bloom: np.ndarray,
    out: np.ndarray,
    st_hash: np.ndarray,
    st_arr: np.ndarray,
    st_idx: np.ndarray,
) -> bool:
    """Walk one JSON document in ``buf[i:end]``; store wanted numeric leaves into ``out``.

    ``bloom[h & 255]`` is a quick reject for path hashes that are not wanted; ``st_*`` are the
    container stack (preallocated by the caller, its size bounds the nesting depth).
    """
    max_depth = st_hash.size
    depth = 0
    hv = FNV_OFFSET  # path hash of the value about to be parsed
    while True:
        # ---- parse a value whose path hash is hv
        i = _skip_ws(buf, i, end)
        if i >= end:
            return False
        c = buf[i]
        if c == 123 or c == 91:  # '{' or '['
            if depth == max_depth:
                return False
            st_hash[depth] = hv
            st_arr[depth] = c == 91
            st_idx[depth] = 0
            depth += 1
            i = _skip_ws(buf, i + 1, end)
            if i >= end:
                return False
            if buf[i] == (93 if c == 91 else 125):  # empty container
                i += 1
                depth -= 1
            elif c == 91:
                hv = _fnv_byte(st_hash[depth - 1], np.uint8(91))
                hv = _fnv_byte(hv, np.uint8(48))
                hv = _fnv_byte(hv, np.uint8(93))
                continue
            else:
                # first key
                ok, hv, i = _parse_key(buf, i, end, st_hash[depth - 1], depth == 1)
                if not ok:
                    return False
                continue
        elif c == 34:  # string: skip
            i += 1
            while i < end and buf[i] != 34:
                if buf[i] == 92:
                    i += 1
                i += 1
            if i >= end:
                return False
            i += 1
        elif c == 116 or c == 102 or c == 110:  # true false null
            k = _lookup(wanted, nw, hv, bloom)
            if c == 116:
                val, step = 1.0, 4
            elif c == 102:
                val, step = 0.0, 5
            else:
                val, step = np.nan, 4
            if i + step > end:
                return False
            if k >= 0:
                out[k] = val
            i += step
        else:
            k = _lookup(wanted, nw, hv, bloom)
            if k >= 0:
                val, j = _parse_number(buf, i, end)
                if j < 0:
                    return False
                out[k] = val
                i = j
            else:
                j = i
                while j < end and _NUMCHAR[buf[j]]:
                    j += 1
                if j == i:
                    return False
                i = j
        # ---- after a value: close containers / move to the next member
        while True:
            if depth == 0:
                return True
            i = _skip_ws(buf, i, end)
            if i >= end:
                return False
            c = buf[i]
            if c == 44:  # ','
                i += 1
                if st_arr[depth - 1]:
                    st_idx[depth - 1] += 1
                    hv = _fnv_byte(st_hash[depth - 1], np.uint8(91))
                    idx = st_idx[depth - 1]
                    # digits of idx, most significant first
                    div = 1
                    while div * 10 <= idx:
                        div *= 10
                    while div > 0:
                        hv = _fnv_byte(hv, np.uint8(48 + (idx // div) % 10))
                        div //= 10
                    hv = _fnv_byte(hv, np.uint8(93))
                else:
                    i = _skip_ws(buf, i, end)
                    ok, hv, i = _parse_key(buf, i, end, st_hash[depth - 1], depth == 1)
                    if not ok:
                        return False
                break
            elif c == 125 or c == 93:
                if (c == 93) != st_arr[depth - 1]:
                    return False
                depth -= 1
                i += 1
            else:
                return False


@njit(cache=True)
def _parse_key(
    buf: np.ndarray, i: int, end: int, base: np.uint64, root: bool
) -> tuple[bool, np.uint64, int]:
    """Parse ``"key" :`` at ``buf[i]``; return (ok, hash of base.key, index after the colon)."""
    h = base
    if i >= end or buf[i] != 34:
        return False, h, i
    if not root:
        h = _fnv_byte(h, np.uint8(46))  # '.'
    i += 1
    while i < end and buf[i] != 34:
        if buf[i] == 92:
            h = _fnv_byte(h, buf[i])
            i += 1
            if i >= end:
                return False, h, i
        h = _fnv_byte(h, buf[i])
        i += 1
    if i >= end:
        return False, h, i
    i = _skip_ws(buf, i + 1, end)
    if i >= end or buf[i] != 58:  # ':'
        return False, h, i
    return True, h, i + 1


@njit(cache=True)
def message_offsets(buf: np.ndarray, n_msgs: int) -> np.ndarray:
    """Byte offsets of the ``n_msgs`` Message records of a chunk (framing already checked)."""
    offs = np.empty(n_msgs, dtype=np.int64)
    pos = 0
    m = 0
    n = buf.size
    while pos + 9 <= n and m < n_msgs:
        length = _u64(buf, pos + 1)
        if buf[pos] == 5:
            offs[m] = pos
            m += 1
        pos = pos + 9 + length
    return offs


@njit(cache=True, parallel=True)
def decode_messages(
    buf: np.ndarray,
    offsets: np.ndarray,
    chan_slot: np.ndarray,
    json_slot: np.ndarray,
    wanted: np.ndarray,
    n_wanted: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Decode the Message records at ``offsets`` of a decompressed chunk.

    ``chan_slot[channel_id]`` is the output slot of a channel (-1: skip it); ``json_slot[slot]``
    says whether the slot is JSON (values parsed here) or not (payload offsets returned for a
    Python decoder). ``wanted[slot, k]`` are the path hashes wanted for the slot.

    Returns ``(slot, log_time, values, data_offset, data_length, first_bad)`` for every message
    (``slot`` -1 for skipped channels); ``first_bad`` is the index of the first message whose
    JSON is malformed, -1 if none.
    """
    n_msgs = offsets.size
    slot = np.empty(n_msgs, dtype=np.int32)
    log_time = np.empty(n_msgs, dtype=np.int64)
    kmax = max(wanted.shape[1], 1)
    values = np.full((n_msgs, kmax), np.nan)
    data_off = np.empty(n_msgs, dtype=np.int64)
    data_len = np.empty(n_msgs, dtype=np.int64)
    bad = np.full(n_msgs, False)
    bloom = np.zeros((wanted.shape[0], 256), dtype=np.bool_)
    for s_ in range(wanted.shape[0]):
        for k in range(n_wanted[s_]):
            bloom[s_, wanted[s_, k] & np.uint64(255)] = True
    # blocks of messages, one container stack per block (numba threads share nothing else)
    n_blocks = max(1, min(64, n_msgs // 256))
    for b in prange(n_blocks):
        st_hash = np.empty(64, dtype=np.uint64)
        st_arr = np.empty(64, dtype=np.bool_)
        st_idx = np.empty(64, dtype=np.int64)
        lo = b * n_msgs // n_blocks
        hi = (b + 1) * n_msgs // n_blocks
        for m in range(lo, hi):
            pos = offsets[m]
            length = _u64(buf, pos + 1)
            body = pos + 9
            end = body + length
            ch = _u16(buf, body)
            s = chan_slot[ch]
            slot[m] = s
            log_time[m] = _u64(buf, body + 6)
            data_off[m] = body + 22
            data_len[m] = length - 22
            if s >= 0 and json_slot[s]:
                ok = _parse_json(
                    buf,
                    body + 22,
                    end,
                    wanted[s],
                    n_wanted[s],
                    bloom[s],
                    values[m],
                    st_hash,
                    st_arr,
                    st_idx,
                )
                if not ok:
                    bad[m] = True
    first_bad = -1
    for m in range(n_msgs):
        if bad[m]:
            first_bad = m
            break
    return slot, log_time, values, data_off, data_len, first_bad
