"""Columnar decoding of JSON-encoded MCAP messages (the fast path of :mod:`importers.mcap_file`).

The pure-Python ``mcap`` reader builds one Python object per record and ``json.loads`` builds a
dict per message: about 10^5 messages/s. Here a decompressed chunk is scanned once by a numba
kernel that walks the record framing (MCAP spec, "Chunk" records) and a minimal JSON tokenizer
over each message payload, writing only the requested numeric leaves into a float64 matrix.

Field paths are identified by a 64-bit FNV-style hash of their keys (8 bytes per multiply)
and array indexes (:func:`path_hash`), computed incrementally while walking the document, so
arbitrary key order and extra keys are fine. Escaped keys (``\u00e4``...) are decoded first.

Numbers are parsed as ``mantissa * 10**exponent`` with up to 19 significant digits: exact (the
classic fast path) when the mantissa is below 2**53 and |exponent| <= 22, otherwise within a
couple of ulp of the correctly rounded value, far below any sensor's resolution.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

FNV_OFFSET = np.uint64(0xCBF29CE484222325)
FNV_PRIME = np.uint64(0x100000001B3)
_MASK = (1 << 64) - 1

# status codes returned by the kernel
OK = 0
BAD_FRAMING = 1
BAD_JSON = 2

TEMPLATE_BYTES = 8192  # messages up to this size (and TEMPLATE_NUMBERS numbers) get a template
TEMPLATE_NUMBERS = 512
_NUMCHAR = np.zeros(256, dtype=np.bool_)
_NUMCHAR[[ord(c) for c in "0123456789.+-eE"]] = True
_POW10 = np.array([10.0**k for k in range(309)], dtype=np.float64)


def _mix(h: int, x: int) -> int:
    return ((h ^ x) * 0x100000001B3) & _MASK


def path_hash(path: str) -> int:
    """Hash of a field path (``a.b[2].c``) as the kernel computes it while walking a document.

    Per key: mix in KEY_TAG, the key's UTF-8 bytes as little-endian 8-byte words, its length;
    per array index: mix in IDX_TAG ^ index; mix(h, x) = (h ^ x) * FNV_PRIME mod 2**64.
    """
    import re

    h = 0xCBF29CE484222325
    for key, idx in re.findall(r"([^.\[\]]+)|\[(\d+)\]", path):
        if idx:
            h = _mix(h, IDX_TAG ^ int(idx))
        else:
            raw = key.encode()
            h = _mix(h, KEY_TAG)
            for k in range(0, len(raw), 8):
                h = _mix(h, int.from_bytes(raw[k : k + 8], "little"))
            h = _mix(h, len(raw))
    return h


KEY_TAG = 0x2F2F2F2F2F2F2F2F
IDX_TAG = 0x9E3779B97F4A7C15
_KEY_TAG = np.uint64(KEY_TAG)
_IDX_TAG = np.uint64(IDX_TAG)


@njit(cache=True, inline="always")
def _mixn(h: np.uint64, x: np.uint64) -> np.uint64:
    return (h ^ x) * FNV_PRIME


@njit(cache=True, inline="always")
def _u64(buf: np.ndarray, p: int) -> int:
    v = np.uint64(0)
    for k in range(8):
        v |= np.uint64(buf[p + k]) << np.uint64(8 * k)
    return int(v)


@njit(cache=True, inline="always")
def _u16(buf: np.ndarray, p: int) -> int:
    return int(buf[p]) | (int(buf[p + 1]) << 8)


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def index_chunk(
    buf: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray, np.ndarray, Any, Any]:
    """One pass over the records of a decompressed chunk: :func:`scan_records`,
    :func:`message_offsets` and the per-channel tally fused (run in a worker thread).

    Parameters
    ----------
    buf
        The chunk's decompressed records (uint8), MCAP record framing.

    Returns
    -------
    tuple
        ``(message_offsets, other_offsets, other_opcodes, status, channel_ids, counts,
        lowest_log_time, highest_log_time)``: the byte offsets of the Message records before
        any bad framing, the Schema/Channel records as :func:`scan_records` gives them,
        ``status`` (``OK`` or ``BAD_FRAMING``), the distinct channel ids of the messages in
        order of first appearance with their message counts, and the lowest and highest log
        time of the messages [ns] (unsigned 64-bit; 0 and 0 when there are none).
    """
    n = buf.size
    pos = 0
    count = 0
    msg = np.empty(max(16, n // 64), dtype=np.int64)  # grown below when messages are tiny
    offs = np.empty(64, dtype=np.int64)
    ops = np.empty(64, dtype=np.uint8)
    n_other = 0
    slot_of = np.full(65536, -1, dtype=np.int32)  # channel id -> index in ids
    ids = np.empty(64, dtype=np.int64)
    counts = np.zeros(64, dtype=np.int64)
    n_ids = 0
    lo = np.uint64(0xFFFFFFFFFFFFFFFF)
    hi = np.uint64(0)
    status = OK
    while pos < n:
        if pos + 9 > n:
            status = BAD_FRAMING
            break
        op = buf[pos]
        length = _u64(buf, pos + 1)
        end = pos + 9 + length
        if length < 0 or end > n:
            status = BAD_FRAMING
            break
        if op == 5:
            if length < 22:
                status = BAD_FRAMING
                break
            if count == msg.size:
                msg2 = np.empty(msg.size * 2, dtype=np.int64)
                msg2[:count] = msg[:count]
                msg = msg2
            msg[count] = pos
            count += 1
            cid = _u16(buf, pos + 9)
            k = slot_of[cid]
            if k < 0:
                if n_ids == ids.size:
                    ids2 = np.empty(ids.size * 2, dtype=np.int64)
                    counts2 = np.zeros(ids.size * 2, dtype=np.int64)
                    ids2[:n_ids] = ids[:n_ids]
                    counts2[:n_ids] = counts[:n_ids]
                    ids, counts = ids2, counts2
                k = n_ids
                slot_of[cid] = k
                ids[k] = cid
                n_ids += 1
            counts[k] += 1
            t = np.uint64(_u64(buf, pos + 15))
            lo = min(lo, t)
            hi = max(hi, t)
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
    if count == 0:
        lo = np.uint64(0)
    return (
        msg[:count].copy(),
        offs[:n_other],
        ops[:n_other],
        status,
        ids[:n_ids].copy(),
        counts[:n_ids].copy(),
        lo,
        hi,
    )


_ASCII_ZEROS = np.uint64(0x3030303030303030)
_HIGH_NIBBLES = np.uint64(0xF0F0F0F0F0F0F0F0)
_PLUS_SIX = np.uint64(0x0606060606060606)
_ALL_THREES = np.uint64(0x3333333333333333)
_BYTE_PAIRS = np.uint64(0x000000FF000000FF)
_MUL_100_1E6 = np.uint64(100 + (1000000 << 32))
_MUL_1_1E4 = np.uint64(1 + (10000 << 32))


@njit(cache=True, inline="always")
def _word(a: np.ndarray, p: int) -> np.uint64:
    """The 8 bytes ``a[p:p+8]`` as a little-endian word (the caller checks the bounds)."""
    q = np.uint64(p)  # unsigned: no negative-index wraparound, so the loads merge into one
    w = np.uint64(0)
    for k in range(8):
        w |= np.uint64(a[q + np.uint64(k)]) << np.uint64(8 * k)
    return w


@njit(cache=True, inline="always")
def _eight_digits(buf: np.ndarray, i: int, end: int) -> np.int64:
    """The value of the eight ASCII digits at ``buf[i:i+8]``, or -1 if they are not eight
    digits (SWAR: all eight converted in three multiplications)."""
    if i + 8 > end:
        return np.int64(-1)
    w = _word(buf, i)
    if (w & _HIGH_NIBBLES) | (((w + _PLUS_SIX) & _HIGH_NIBBLES) >> np.uint64(4)) != _ALL_THREES:
        return np.int64(-1)
    w -= _ASCII_ZEROS
    w = w * np.uint64(10) + (w >> np.uint64(8))
    w = (
        (w & _BYTE_PAIRS) * _MUL_100_1E6 + ((w >> np.uint64(16)) & _BYTE_PAIRS) * _MUL_1_1E4
    ) >> np.uint64(32)
    return np.int64(w & np.uint64(0xFFFFFFFF))  # signed: int64 + uint64 would be a float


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
        # eight digits at once while all eight are significant and kept (the same mantissa
        # as one at a time: mant * 10**8 + the eight)
        if mant != 0 and nd <= 10:
            e8 = _eight_digits(buf, i, end)
            if e8 >= 0:
                mant = mant * 100000000 + int(e8)
                nd += 8
                i += 8
                continue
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
            if mant != 0 and nd <= 10:
                e8 = _eight_digits(buf, i, end)
                if e8 >= 0:
                    mant = mant * 100000000 + int(e8)
                    nd += 8
                    exp10 -= 8
                    i += 8
                    continue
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


@njit(cache=True, inline="always")
def _skip_ws(buf: np.ndarray, i: int, end: int) -> int:
    while i < end and (buf[i] == 32 or buf[i] == 10 or buf[i] == 13 or buf[i] == 9):
        i += 1
    return i


@njit(cache=True, inline="always")
def _lookup(wanted: np.ndarray, s: int, nw: int, h: np.uint64, bloom: np.ndarray) -> int:
    if not bloom[s, h >> np.uint64(56)]:
        return -1
    for k in range(nw):
        if wanted[s, k] == h:
            return k
    return -1


@njit(cache=True, inline="always")
def _hash_bytes(h: np.uint64, src: np.ndarray, start: int, stop: int) -> np.uint64:
    """Mix ``src[start:stop]`` into ``h`` as KEY_TAG, little-endian 8-byte words, length."""
    h = _mixn(h, _KEY_TAG)
    w0 = start
    while w0 < stop:
        word = np.uint64(0)
        hi = min(w0 + 8, stop)
        for k in range(w0, hi):
            word |= np.uint64(src[k]) << np.uint64(8 * (k - w0))
        h = _mixn(h, word)
        w0 = hi
    return _mixn(h, np.uint64(stop - start))


@njit(cache=True)
def _hex4(buf: np.ndarray, i: int) -> int:
    v = 0
    for k in range(4):
        c = buf[i + k]
        if 48 <= c <= 57:
            d = c - 48
        elif 97 <= c <= 102:
            d = c - 87
        elif 65 <= c <= 70:
            d = c - 55
        else:
            return -1
        v = v * 16 + d
    return v


@njit(cache=True)
def _unescape(buf: np.ndarray, start: int, stop: int, out: np.ndarray) -> int:
    """Decode a JSON string body with escapes into UTF-8 bytes in ``out``; -1 if invalid."""
    n = 0
    i = start
    while i < stop:
        if n + 4 > out.size:
            return -1
        c = buf[i]
        if c != 92:
            out[n] = c
            n += 1
            i += 1
            continue
        if i + 1 >= stop:
            return -1
        e = buf[i + 1]
        i += 2
        if e == 117:  # \uXXXX, maybe a surrogate pair
            if i + 4 > stop:
                return -1
            cp = _hex4(buf, i)
            i += 4
            if cp < 0:
                return -1
            if 0xD800 <= cp < 0xDC00 and i + 6 <= stop and buf[i] == 92 and buf[i + 1] == 117:
                lo = _hex4(buf, i + 2)
                if 0xDC00 <= lo < 0xE000:
                    cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00)
                    i += 6
            if cp < 0x80:
                out[n] = cp
                n += 1
            elif cp < 0x800:
                out[n] = 0xC0 | (cp >> 6)
                out[n + 1] = 0x80 | (cp & 0x3F)
                n += 2
            elif cp < 0x10000:
                out[n] = 0xE0 | (cp >> 12)
                out[n + 1] = 0x80 | ((cp >> 6) & 0x3F)
                out[n + 2] = 0x80 | (cp & 0x3F)
                n += 3
            else:
                out[n] = 0xF0 | (cp >> 18)
                out[n + 1] = 0x80 | ((cp >> 12) & 0x3F)
                out[n + 2] = 0x80 | ((cp >> 6) & 0x3F)
                out[n + 3] = 0x80 | (cp & 0x3F)
                n += 4
        else:
            if e == 98:
                out[n] = 8
            elif e == 102:
                out[n] = 12
            elif e == 110:
                out[n] = 10
            elif e == 114:
                out[n] = 13
            elif e == 116:
                out[n] = 9
            elif e == 34 or e == 92 or e == 47:
                out[n] = e
            else:
                return -1
            n += 1
    return n


@njit(cache=True, inline="always")
def _parse_key(
    buf: np.ndarray, i: int, end: int, base: np.uint64, scratch: np.ndarray
) -> tuple[bool, np.uint64, int]:
    """Parse ``"key" :`` at ``buf[i]``; return (ok, hash of base + key, index after the colon).

    Keys are hashed as their decoded UTF-8 (escapes such as ``\u00e4`` decoded first).
    """
    if i >= end or buf[i] != 34:
        return False, base, i
    start = i + 1
    j = start
    escaped = False
    while j < end and buf[j] != 34:
        if buf[j] == 92:
            escaped = True
            j += 1
        j += 1
    if j >= end:
        return False, base, j
    if escaped:
        n = _unescape(buf, start, j, scratch)
        if n < 0:
            return False, base, j
        h = _hash_bytes(base, scratch, 0, n)
    else:
        h = _hash_bytes(base, buf, start, j)
    i = _skip_ws(buf, j + 1, end)
    if i >= end or buf[i] != 58:  # ':'
        return False, h, i
    return True, h, i + 1


@njit(cache=True)
def _parse_json(
    buf: np.ndarray,
    i: int,
    end: int,
    wanted: np.ndarray,
    s: int,
    bloom: np.ndarray,
    values: np.ndarray,
    m: int,
    st_hash: np.ndarray,
    st_arr: np.ndarray,
    st_idx: np.ndarray,
    scratch: np.ndarray,
    rec: np.ndarray,
) -> int:
    """Walk one JSON document in ``buf[i:end]``; store the wanted numeric leaves of slot ``s``
    into ``values[m]``. ``bloom[s, h >> 56]`` rejects most unwanted paths at once; ``st_*``
    are the container stack (preallocated; its size bounds the nesting depth).

    Returns the number of numbers in the document (-1 if it is malformed); the first
    ``rec.shape[0]`` of them are recorded as ``(start, end, wanted index or -1)`` rows in
    ``rec`` (the message's template, see :func:`_match_template`), with wanted true/false/null
    constants as ``(start, end, -(index + 2))``.
    """
    nrec = 0
    cap = rec.shape[0]
    nw = wanted.shape[1]
    max_depth = st_hash.size
    depth = 0
    hv = FNV_OFFSET  # path hash of the value about to be parsed
    while True:
        # ---- a value whose path hash is hv
        i = _skip_ws(buf, i, end)
        if i >= end:
            return -1
        c = buf[i]
        if c == 123 or c == 91:  # '{' or '['
            if depth == max_depth:
                return -1
            st_hash[depth] = hv
            st_arr[depth] = c == 91
            st_idx[depth] = 0
            depth += 1
            i = _skip_ws(buf, i + 1, end)
            if i >= end:
                return -1
            if buf[i] == (93 if c == 91 else 125):  # empty container
                i += 1
                depth -= 1
            elif c == 91:
                hv = _mixn(hv, _IDX_TAG)
                continue
            else:
                ok, hv, i = _parse_key(buf, i, end, hv, scratch)
                if not ok:
                    return -1
                continue
        elif c == 34:  # a string: skipped
            i += 1
            while i < end and buf[i] != 34:
                if buf[i] == 92:
                    i += 1
                i += 1
            if i >= end:
                return -1
            i += 1
        elif c == 116 or c == 102 or c == 110:  # true false null
            k = _lookup(wanted, s, nw, hv, bloom)
            # true/false are not measurements: NaN, so that a boolean where a number belongs
            # is refused by the resampler (naming the sample) instead of read as 1.0 or 0.0
            val = np.nan
            step = 5 if c == 102 else 4
            if i + step > end:
                return -1
            if k >= 0:
                values[k, m] = val
                # a wanted constant: the template compares its text and sets its value
                if nrec < cap:
                    rec[nrec, 0] = i
                    rec[nrec, 1] = i + step
                    rec[nrec, 2] = -(k + 2)
                nrec += 1
            i += step
        else:
            k = _lookup(wanted, s, nw, hv, bloom)
            if k >= 0:
                val, j = _parse_number(buf, i, end)
                if j < 0:
                    return -1
                values[k, m] = val
            else:
                j = i
                while j < end and _NUMCHAR[buf[j]]:
                    j += 1
                if j == i:
                    return -1
            if nrec < cap:
                rec[nrec, 0] = i
                rec[nrec, 1] = j
                rec[nrec, 2] = k
            nrec += 1
            i = j
        # ---- after a value: close containers / move to the next member
        while True:
            if depth == 0:
                return nrec
            i = _skip_ws(buf, i, end)
            if i >= end:
                return -1
            c = buf[i]
            if c == 44:  # ','
                i += 1
                if st_arr[depth - 1]:
                    st_idx[depth - 1] += 1
                    hv = _mixn(st_hash[depth - 1], _IDX_TAG ^ np.uint64(st_idx[depth - 1]))
                else:
                    i = _skip_ws(buf, i, end)
                    ok, hv, i = _parse_key(buf, i, end, st_hash[depth - 1], scratch)
                    if not ok:
                        return -1
                break
            elif c == 125 or c == 93:
                if (c == 93) != st_arr[depth - 1]:
                    return -1
                depth -= 1
                i += 1
            else:
                return -1


@njit(cache=True, inline="always")
def _same_bytes(a: np.ndarray, p: int, b: np.ndarray, q: int, n: int) -> bool:
    """``a[p:p+n] == b[q:q+n]``, eight bytes at a time (both ranges in bounds)."""
    j = 0
    while j + 8 <= n:
        if _word(a, p + j) != _word(b, q + j):
            return False
        j += 8
    while j < n:
        if a[p + j] != b[q + j]:
            return False
        j += 1
    return True


@njit(cache=True, inline="always")
def _match_template(
    buf: np.ndarray,
    i: int,
    end: int,
    tmpl: np.ndarray,
    s: int,
    tlen: int,
    tnum: np.ndarray,
    nnum: int,
    values: np.ndarray,
    m: int,
) -> bool:
    """Decode a message shaped like slot ``s``'s template, or return False.

    A template is an earlier message of the slot with its numbers cut out: the bytes between
    numbers (keys, punctuation, strings, true/false/null) must match exactly, so the
    document has the same structure and its numbers the same paths; only the numbers are
    parsed. Any difference (other keys, order, spacing, a changed string) returns False and
    the caller parses the message in full. Serializers write messages of one topic
    identically, which makes this the common case.
    """
    pos_t = 0
    p = i
    base = s * TEMPLATE_BYTES  # the slot's template in the flat ``tmpl``
    for q in range(nnum):
        lit = tnum[s, q, 0] - pos_t
        if p + lit > end or not _same_bytes(buf, p, tmpl, base + pos_t, lit):
            return False
        p += lit
        k = tnum[s, q, 2]
        if k <= -2:  # a wanted true/false/null: same text as the template, known value
            a, z = tnum[s, q, 0], tnum[s, q, 1]
            if p + (z - a) > end or not _same_bytes(buf, p, tmpl, base + a, z - a):
                return False
            values[-k - 2, m] = np.nan  # true/false/null: no number (see _parse_json)
            p += z - a
            pos_t = z
            continue
        if k >= 0:
            val, p2 = _parse_number(buf, p, end)
            if p2 < 0:
                return False
            values[k, m] = val
        else:
            p2 = p
            while p2 < end and _NUMCHAR[buf[p2]]:
                p2 += 1
            if p2 == p:
                return False
        p = p2
        pos_t = tnum[s, q, 1]
    lit = tlen - pos_t
    return p + lit == end and _same_bytes(buf, p, tmpl, base + pos_t, lit)


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def decode_messages(
    buf: np.ndarray,
    offsets: np.ndarray,
    chan_slot: np.ndarray,
    json_slot: np.ndarray,
    wanted: np.ndarray,
    n_wanted: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Decode the Message records at ``offsets`` of a decompressed chunk.

    ``chan_slot[channel_id]`` is the output slot of a channel (-1: skip it); ``json_slot[slot]``
    says whether the slot is JSON (values parsed here) or not (payload offsets returned for a
    Python decoder). ``wanted[slot, k]`` are the path hashes wanted for the slot.

    Returns ``(slot, log_time, values, data_offset, data_length, bad)`` for the kept messages,
    grouped by slot (``slot`` sorted, file order within a slot); ``values`` is
    ``(n_fields, n_kept)`` so that each field is contiguous; ``bad`` flags messages whose JSON
    is malformed.
    """
    n_msgs = offsets.size
    n_slots = wanted.shape[0]
    kmax = max(wanted.shape[1], 1)
    # pass 1: which slot each message goes to, rows grouped by slot
    msg_slot = np.empty(n_msgs, dtype=np.int32)
    start = np.zeros(n_slots + 1, dtype=np.int64)
    for m in range(n_msgs):
        s = chan_slot[_u16(buf, offsets[m] + 9)]
        msg_slot[m] = s
        if s >= 0:
            start[s + 1] += 1
    for s in range(n_slots):
        start[s + 1] += start[s]
    n_keep = start[n_slots]
    nxt = start[:n_slots].copy()
    slot = np.empty(n_keep, dtype=np.int32)
    log_time = np.empty(n_keep, dtype=np.int64)
    values = np.full((kmax, n_keep), np.nan)
    data_off = np.empty(n_keep, dtype=np.int64)
    data_len = np.empty(n_keep, dtype=np.int64)
    bad = np.full(n_keep, False)
    bloom = np.zeros((n_slots, 256), dtype=np.bool_)
    for s_ in range(n_slots):
        for k in range(n_wanted[s_]):
            bloom[s_, wanted[s_, k] >> np.uint64(56)] = True
    # templates: per slot, the last fully parsed message (see _match_template)
    tmpl = np.empty(n_slots * TEMPLATE_BYTES, dtype=np.uint8)  # slot s at s * TEMPLATE_BYTES
    tlen = np.full(n_slots, -1, dtype=np.int64)  # -1: no template yet
    tnum = np.empty((n_slots, TEMPLATE_NUMBERS, 3), dtype=np.int64)
    nnum = np.zeros(n_slots, dtype=np.int64)
    st_hash = np.empty(64, dtype=np.uint64)
    st_arr = np.empty(64, dtype=np.bool_)
    st_idx = np.empty(64, dtype=np.int64)
    scratch = np.empty(4096, dtype=np.uint8)  # decoded escaped keys
    rec = np.empty((TEMPLATE_NUMBERS, 3), dtype=np.int64)
    # pass 2 (serial on purpose: a parallel region per chunk cost more than it saved on
    # shared cores, 20 us/message measured; chunks run on two threads instead)
    for m in range(n_msgs):
        s = msg_slot[m]
        if s < 0:
            continue
        r = nxt[s]
        nxt[s] += 1
        pos = offsets[m]
        length = _u64(buf, pos + 1)
        body = pos + 9
        end = body + length
        first = body + 22
        slot[r] = s
        log_time[r] = _u64(buf, body + 6)
        data_off[r] = first
        data_len[r] = length - 22
        if not json_slot[s]:
            continue
        if tlen[s] >= 0 and _match_template(
            buf, first, end, tmpl, s, tlen[s], tnum, nnum[s], values, r
        ):
            continue
        values[:, r] = np.nan  # a failed template match may have written some
        got = _parse_json(
            buf, first, end, wanted, s, bloom, values, r, st_hash, st_arr, st_idx, scratch, rec
        )
        if got < 0:
            bad[r] = True
        elif got <= TEMPLATE_NUMBERS and end - first <= TEMPLATE_BYTES:
            # this message becomes the slot's template
            n = end - first
            tmpl[s * TEMPLATE_BYTES : s * TEMPLATE_BYTES + n] = buf[first:end]
            tlen[s] = n
            for q in range(got):
                tnum[s, q, 0] = rec[q, 0] - first
                tnum[s, q, 1] = rec[q, 1] - first
                tnum[s, q, 2] = rec[q, 2]
            nnum[s] = got
        else:
            tlen[s] = -1
    return slot, log_time, values, data_off, data_len, bad
