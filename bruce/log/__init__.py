"""Recordings of the blackboard: the MCAP file format written by :mod:`bruce.log.recorder`, and readers.

* :mod:`bruce.log.format` - encoding names and the self-describing schema record (dtype, hash, units, docs).
* :mod:`bruce.log.reader` - :func:`~bruce.log.reader.read_log`: every segment of a recording as numpy arrays,
  also from a file truncated by a crash (read up to the last complete chunk).
* :mod:`bruce.log.info`, :mod:`bruce.log.plot`, :mod:`bruce.log.export` - ``bruce log info|plot|export``.

See docs/recording.md.
"""
