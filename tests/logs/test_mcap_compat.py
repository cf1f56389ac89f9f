"""Files open with the mcap library's own reader; images decode as foxglove.CompressedImage."""

from __future__ import annotations

import json

import cv2
import jsonschema
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from logs import channels as ch
from logs.reader import read_metadata


def test_summary_lists_every_channel_with_its_schema(sample_file):
    with open(sample_file, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(topics) == set(ch.CHANNELS)
    for topic, spec in ch.CHANNELS.items():
        chan = topics[topic]
        schema = summary.schemas[chan.schema_id]
        assert (chan.message_encoding, schema.encoding, schema.name) == (
            spec.message_encoding, spec.schema_encoding, spec.schema_name)
    counts = summary.statistics.channel_message_counts
    by_topic = {topics_c.topic: counts.get(cid, 0) for cid, topics_c in summary.channels.items()}
    assert by_topic["/camera/image"] == 20 and by_topic["/can/frames"] == 60


def test_images_decode_as_compressed_image_holding_a_valid_jpeg(sample_file):
    with open(sample_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        images = [(m, d) for _, _, m, d in reader.iter_decoded_messages(topics=["/camera/image"])]
    assert len(images) == 20
    for message, dynamic in images:
        # mcap-protobuf-support builds the class from the file's own schema ...
        assert dynamic.DESCRIPTOR.full_name == "foxglove.CompressedImage"
        # ... and foxglove-schemas-protobuf's class parses the same bytes.
        decoded = CompressedImage.FromString(message.data)
        assert decoded.SerializeToString() == dynamic.SerializeToString()
        assert decoded.format == "jpeg" and decoded.data[:2] == b"\xff\xd8"
        assert decoded.timestamp.ToNanoseconds() == message.log_time
        bgr = cv2.imdecode(np.frombuffer(decoded.data, np.uint8), cv2.IMREAD_COLOR)
        assert bgr.shape == (24, 32, 3)
        # Mostly the green field (RGB 26, 115, 31), so the colours survived BGR <-> RGB.
        assert abs(float(np.median(bgr[..., 1])) - 115) < 10
        assert float(np.median(bgr[..., 2])) < 50


def test_json_messages_match_their_channels_json_schema(sample_file):
    with open(sample_file, "rb") as f:
        reader = make_reader(f)
        seen = set()
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding != "json":
                continue
            jsonschema.validate(json.loads(message.data), json.loads(schema.data))
            seen.add(channel.topic)
    # every JSON channel had a message
    assert seen == {t for t, s in ch.CHANNELS.items() if s.kind == ch.KIND_JSON}


def test_every_json_schema_is_a_valid_json_schema():
    for spec in ch.CHANNELS.values():
        if spec.kind == ch.KIND_JSON:
            jsonschema.Draft202012Validator.check_schema(spec.json_schema)


def test_metadata_record_holds_config_version_git_revision_and_seed(sample_file):
    meta = read_metadata(sample_file)
    assert meta["config"] == {"camera": {"backend": "fake"}}
    assert meta["seed"] == "7"
    assert meta["version"] and meta["git_revision"]
    assert meta["recorder_config"]["chunk_bytes"] == 4096
    with open(sample_file, "rb") as f:
        names = [m.name for m in make_reader(f).iter_metadata()]
    assert names == [ch.METADATA_NAME]
