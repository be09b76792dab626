"""The blackboard: typed records in POSIX shared memory, one writer and many readers per segment.

>>> from bruce.shm import Segment, schemas
>>> w = Segment.create("sense", schemas.SENSE, namespace="demo")     # writer, mode 0600, /bruce.demo.sense
>>> r = Segment.attach("sense", schemas.SENSE, namespace="demo")     # reader (SchemaMismatch if it differs)
>>> w.write(schemas.SENSE.record(accel=[0, 0, 9.81]))                # -> new sequence number
>>> rec, seq, t_ns = r.read()                                        # consistent copy, never a live view
>>> rec, seq, t_ns = r.wait_newer(seq, timeout=0.1)                  # futex wait; TimeoutError after 0.1 s

See :mod:`bruce.shm.segment` for the guarantees, :mod:`bruce.shm.schemas` for the segments of the stack and
docs/blackboard.md for the design, the memory ordering and what was verified where.
"""

from bruce.shm.errors import (NotWritable, SchemaMismatch, SegmentNotFound, ShmError, StaleWriter,
                              WriterExists)
from bruce.shm.segment import Segment, SegmentStatus

__all__ = ["Segment", "SegmentStatus", "ShmError", "SegmentNotFound", "SchemaMismatch", "WriterExists",
           "StaleWriter", "NotWritable"]
