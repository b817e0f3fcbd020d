"""Protocol buffers of the qpkin service (generated code lives in ``qpkin.proto.qpkin.v1``)."""
