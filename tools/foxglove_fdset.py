"""Writes the FileDescriptorSet of the foxglove protobuf schemas that esd-replay writes and reads.

The descriptors come from the official `foxglove-schemas-protobuf` package (PyPI), so the synthetic
recordings carry exactly the schemas Foxglove's own writers embed.

    pip install foxglove-schemas-protobuf==0.4.0
    python tools/foxglove_fdset.py crates/esd-recording/src/schemas/foxglove.fdset
"""

import sys

from google.protobuf import descriptor_pb2
from foxglove_schemas_protobuf import (
    CameraCalibration_pb2,
    CompressedImage_pb2,
    CompressedVideo_pb2,
    PoseInFrame_pb2,
    RawImage_pb2,
)


def add_file(fd, fds, seen):
    if fd.name in seen:
        return
    for dep in fd.dependencies:
        add_file(dep, fds, seen)
    proto = descriptor_pb2.FileDescriptorProto()
    fd.CopyToProto(proto)
    fds.file.append(proto)
    seen.add(fd.name)


def main():
    fds = descriptor_pb2.FileDescriptorSet()
    seen = set()
    for module in (CompressedImage_pb2, CompressedVideo_pb2, RawImage_pb2, PoseInFrame_pb2, CameraCalibration_pb2):
        add_file(module.DESCRIPTOR, fds, seen)
    with open(sys.argv[1], "wb") as f:
        f.write(fds.SerializeToString(deterministic=True))
    print(f"{len(fds.file)} files: {', '.join(f.name for f in fds.file)}")


if __name__ == "__main__":
    main()
