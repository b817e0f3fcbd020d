"""The ``qpkin`` protobuf package (see ``qpkin/proto/qpkin/v1/controller.proto``)."""
