"""Generated stubs of ``qpkin/v1/controller.proto`` (package ``qpkin.v1``).

Regenerate with ``scripts/gen_proto.sh``; ``tests/test_proto.py`` fails when they drift.
"""
