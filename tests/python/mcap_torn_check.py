"""Read an hfpc MCAP recording whose writer was killed with the official Python `mcap` reader
(pip install mcap), streaming (NonSeekingReader: a torn file has no summary or footer to seek
with), up to the point where the file was cut. Prints one JSON object: the messages read per
topic and the error that ended the stream (null when the file was complete).

Usage: mcap_torn_check.py FILE
"""

import json
import sys

from mcap.reader import NonSeekingReader


def main():
    counts = {}
    seqs = {}
    ended_by = None
    with open(sys.argv[1], "rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True)
        try:
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                seqs.setdefault(channel.topic, []).append(message.sequence)
        except Exception as e:  # the torn tail: whatever the reader raises there
            ended_by = f"{type(e).__name__}: {e}"
    contiguous = {t: s == list(range(s[0], s[0] + len(s))) for t, s in seqs.items()}
    print(json.dumps({"counts": counts, "ended_by": ended_by, "contiguous": contiguous}))


if __name__ == "__main__":
    main()
