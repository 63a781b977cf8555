"""Reads an MCAP recording with the reference Python reader (CRCs validated) and prints, as
JSON, the messages per topic, whether the file has its summary, the summary's message count,
and where reading stopped for a file whose writer was killed."""

import json
import sys

from mcap.reader import NonSeekingReader, make_reader


def main(path: str) -> None:
    counts: dict[str, int] = {}
    schemas: dict[str, str] = {}
    error = None
    with open(path, "rb") as f:
        summary = None
        try:
            summary = make_reader(f, validate_crcs=True).get_summary()
        except Exception as e:  # no footer or summary: a killed writer
            error = repr(e)
        f.seek(0)
        reader = make_reader(f, validate_crcs=True) if summary is not None else NonSeekingReader(f, validate_crcs=True)
        try:
            # In file order: ordering by log time would hold every message back until the end,
            # which a killed writer's file never reaches.
            for schema, channel, _message in reader.iter_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                schemas[channel.topic] = schema.name if schema else ""
        except Exception as e:
            if summary is not None:
                raise
            error = repr(e)
    stats = summary.statistics if summary is not None else None
    print(
        json.dumps(
            {
                "complete": summary is not None,
                "counts": counts,
                "schemas": schemas,
                "message_count": stats.message_count if stats else None,
                "stopped": error if summary is None else None,
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1])
