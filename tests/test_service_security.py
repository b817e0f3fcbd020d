"""Security of the service against real server processes: the 127.0.0.1 default bind, TLS and
mutual TLS (certificates made here, at test time, with ``cryptography``), the shared auth
token, and the config-upload policy (off by default; builtin robots or files under
``--model-dir`` only; a refusal never echoes a file)."""

from __future__ import annotations

import datetime
import ipaddress
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import grpc
import pytest
import yaml
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID
from grpc_health.v1 import health_pb2, health_pb2_grpc
from hypothesis import given, seed, settings
from hypothesis import strategies as st

import qpkin
import qpkin.config
from qpkin import Status
from qpkin.client import Client
from qpkin.robot import builtin_model_path
from qpkin.service.process import ServerProcess
from qpkin.service.security import UploadPolicy
from qpkin.service.session import PermissionDenied
from qpkin.transport import ChannelSecurity

CONFIG = "panda_circle"
Q = qpkin.Robot.builtin("panda").q_home


# ---------------------------------------------------------------------- certificates
@dataclass(frozen=True)
class Pki:
    ca: Path
    server_cert: Path
    server_key: Path
    client_cert: Path
    client_key: Path
    rogue_cert: Path  # signed by another CA
    rogue_key: Path


def _key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def _write_key(key: ec.EllipticCurvePrivateKey, path: Path) -> Path:
    path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                       serialization.NoEncryption()))
    os.chmod(path, 0o600)
    return path


def _cert(subject: str, key: ec.EllipticCurvePrivateKey, issuer: x509.Certificate | None,
          issuer_key: ec.EllipticCurvePrivateKey, ca: bool, server: bool) -> x509.Certificate:
    now = datetime.datetime.now(datetime.timezone.utc)
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)])
    b = (x509.CertificateBuilder().subject_name(name)
         .issuer_name(issuer.subject if issuer is not None else name)
         .public_key(key.public_key()).serial_number(x509.random_serial_number())
         .not_valid_before(now - datetime.timedelta(minutes=5))
         .not_valid_after(now + datetime.timedelta(days=1))
         .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True))
    if server:
        b = b.add_extension(x509.SubjectAlternativeName(
            [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]), critical=False)
    return b.sign(issuer_key, hashes.SHA256())


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Pki:
    d = tmp_path_factory.mktemp("pki")
    ca_key, rogue_ca_key = _key(), _key()
    ca = _cert("qpkin test CA", ca_key, None, ca_key, ca=True, server=False)
    rogue_ca = _cert("rogue CA", rogue_ca_key, None, rogue_ca_key, ca=True, server=False)
    out: dict[str, Path] = {"ca": d / "ca.pem"}
    out["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    for who, issuer, issuer_key, server in (("server", ca, ca_key, True), ("client", ca, ca_key, False),
                                            ("rogue", rogue_ca, rogue_ca_key, False)):
        key = _key()
        cert = _cert(f"qpkin {who}", key, issuer, issuer_key, ca=False, server=server)
        out[f"{who}_cert"] = d / f"{who}.pem"
        out[f"{who}_cert"].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        out[f"{who}_key"] = _write_key(key, d / f"{who}.key")
    return Pki(**out)


def code_of(exc: pytest.ExceptionInfo[grpc.RpcError]) -> grpc.StatusCode:
    return exc.value.code()  # type: ignore[no-any-return, attr-defined]


def health(port: int, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "qpkin.service.commands", "health", "--port", str(port),
                           "--timeout", "3", *extra], capture_output=True, text=True, timeout=60, check=False)


# ---------------------------------------------------------------------- defaults
def test_serve_binds_loopback_by_default(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "qpkin.service.commands", "serve", "--port", "0", "--metrics-port", "-1",
           "--udp", "0"]
    with ServerProcess(command=cmd) as srv:
        serving = srv.events("serving")[0]
        assert serving["host"] == "127.0.0.1"
        assert serving["tls"] is False and serving["config_upload"] is False
    cli = subprocess.run([sys.executable, "-m", "qpkin.cli", "serve", "--help"], capture_output=True,
                         text=True, timeout=60, check=False, env=dict(os.environ, COLUMNS="200"))
    assert "127.0.0.1" in cli.stdout


# ---------------------------------------------------------------------- TLS
@pytest.fixture(scope="module")
def tls_server(pki: Pki) -> Iterator[ServerProcess]:
    args = ["--tls-cert", str(pki.server_cert), "--tls-key", str(pki.server_key)]
    with ServerProcess(metrics_port=-1, udp=0, args=args) as srv:
        yield srv


def test_a_plaintext_client_fails_against_a_tls_server(tls_server: ServerProcess, pki: Pki) -> None:
    with pytest.raises((grpc.RpcError, TimeoutError)):
        Client(tls_server.address, config_name=CONFIG, timeout=3.0)
    assert health(tls_server.port).returncode == 1
    with grpc.insecure_channel(tls_server.address) as ch, pytest.raises(grpc.RpcError) as exc:
        health_pb2_grpc.HealthStub(ch).Check(health_pb2.HealthCheckRequest(), timeout=3)
    assert code_of(exc) in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)


def test_a_tls_client_and_health_work_with_the_ca(tls_server: ServerProcess, pki: Pki) -> None:
    sec = ChannelSecurity(tls_ca=pki.ca)
    with Client(tls_server.address, config_name=CONFIG, security=sec, transport="udp", tick_timeout=2.0) as c:
        assert c.tick(Q).status is Status.OK  # the first tick holds the measured state
        assert c.tick(Q).seq == 2  # answered (a stall of the shared machine may make it a hold)
    out = health(tls_server.port, "--tls-ca", str(pki.ca))
    assert out.returncode == 0 and "SERVING" in out.stdout
    # a CA that did not sign the server's certificate: no connection
    with pytest.raises((grpc.RpcError, TimeoutError)):
        Client(tls_server.address, config_name=CONFIG, timeout=3.0,
               security=ChannelSecurity(tls_ca=pki.rogue_cert))


def test_mutual_tls_requires_a_client_certificate_from_the_ca(pki: Pki) -> None:
    args = ["--tls-cert", str(pki.server_cert), "--tls-key", str(pki.server_key),
            "--tls-client-ca", str(pki.ca)]
    with ServerProcess(metrics_port=-1, args=args) as srv:
        with pytest.raises((grpc.RpcError, TimeoutError)):  # TLS without a client certificate
            Client(srv.address, config_name=CONFIG, timeout=3.0, security=ChannelSecurity(tls_ca=pki.ca))
        with pytest.raises((grpc.RpcError, TimeoutError)):  # a certificate from another CA
            Client(srv.address, config_name=CONFIG, timeout=3.0, security=ChannelSecurity(
                tls_ca=pki.ca, tls_cert=pki.rogue_cert, tls_key=pki.rogue_key))
        good = ChannelSecurity(tls_ca=pki.ca, tls_cert=pki.client_cert, tls_key=pki.client_key)
        with Client(srv.address, config_name=CONFIG, security=good) as c:
            assert c.tick(Q).status is Status.OK
        assert health(srv.port, "--tls-ca", str(pki.ca)).returncode == 1
        ok = health(srv.port, "--tls-ca", str(pki.ca), "--tls-cert", str(pki.client_cert),
                    "--tls-key", str(pki.client_key))
        assert ok.returncode == 0 and "SERVING" in ok.stdout


# ---------------------------------------------------------------------- auth token
def test_a_client_without_the_token_gets_unauthenticated(tmp_path: Path) -> None:
    token_file = tmp_path / "token"
    token_file.write_text("s3cret-token-value\n")
    with ServerProcess(metrics_port=-1, args=["--auth-token-file", str(token_file)]) as srv:
        with pytest.raises(grpc.RpcError) as exc:
            Client(srv.address, config_name=CONFIG)
        assert code_of(exc) is grpc.StatusCode.UNAUTHENTICATED
        with pytest.raises(grpc.RpcError) as exc:
            Client(srv.address, config_name=CONFIG, security=ChannelSecurity(auth_token="s3cret-token-valuX"))
        assert code_of(exc) is grpc.StatusCode.UNAUTHENTICATED
        good = ChannelSecurity(auth_token="s3cret-token-value")
        with Client(srv.address, config_name=CONFIG, security=good) as c:
            assert c.tick(Q).status is Status.OK  # the Control stream carries it too
            assert c.status().tick == 1
        assert health(srv.port).returncode == 0  # the health probe needs no secret


# ---------------------------------------------------------------------- config uploads
@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("serve")
    d = root / "models"
    d.mkdir()
    shutil.copy(builtin_model_path("panda"), d / "arm.xml")
    (root / "outside.xml").write_text("<mujoco model='SECRET-OUTSIDE-CONTENT'/>\n")
    (d / "link.xml").symlink_to(root / "outside.xml")
    return d


@pytest.fixture(scope="module")
def upload_server(model_dir: Path) -> Iterator[ServerProcess]:
    with ServerProcess(metrics_port=-1, args=["--allow-config-upload", "--model-dir", str(model_dir)]) as srv:
        yield srv


def packaged_text() -> str:
    return qpkin.config.packaged(CONFIG).read_text()


def with_model(model: str) -> str:
    return packaged_text().replace("  builtin: panda", f"  model: {model}", 1)


def test_an_upload_is_refused_without_allow_config_upload() -> None:
    with ServerProcess(metrics_port=-1) as srv:
        with pytest.raises(grpc.RpcError) as exc:
            Client(srv.address, config_yaml=packaged_text())
        assert code_of(exc) is grpc.StatusCode.PERMISSION_DENIED
        assert "--allow-config-upload" in exc.value.details()  # type: ignore[attr-defined]
        with Client(srv.address, config_name=CONFIG) as c:  # packaged configs by name still work
            assert c.tick(Q).status is Status.OK


@pytest.mark.parametrize("model", ["/etc/passwd", "../outside.xml", "link.xml", "sub/../../outside.xml"])
def test_an_upload_naming_a_file_outside_the_model_dir_is_refused_without_echoing_it(
    upload_server: ServerProcess, model: str
) -> None:
    with pytest.raises(grpc.RpcError) as exc:
        Client(upload_server.address, config_yaml=with_model(model))
    assert code_of(exc) is grpc.StatusCode.PERMISSION_DENIED
    details = exc.value.details()  # type: ignore[attr-defined]
    assert "robot.model" in details and "--model-dir" in details
    assert "root:" not in details and "SECRET-OUTSIDE-CONTENT" not in details and "mujoco" not in details


def test_an_upload_with_a_builtin_or_a_model_dir_file_opens(upload_server: ServerProcess) -> None:
    with Client(upload_server.address, config_yaml=packaged_text()) as c:
        assert c.tick(Q).status is Status.OK
    with Client(upload_server.address, config_yaml=with_model("arm.xml")) as c:
        assert c.info.joint_names == qpkin.Robot.builtin("panda").joint_names
        assert c.tick(Q).status is Status.OK
    assert upload_server.alive()


# ---------------------------------------------------------------------- the policy, as a property
segment = st.sampled_from(["..", ".", "a", "b", "arm.xml", ""])


@seed(20261216)
@settings(max_examples=400, derandomize=True, deadline=None, database=None)
@given(parts=st.lists(segment, min_size=1, max_size=6), absolute=st.booleans(),
       key=st.sampled_from([("robot", "model"), ("tasks", 0, "trajectory", "path")]))
def test_the_upload_policy_admits_exactly_the_paths_inside_the_model_dir(
    tmp_path_factory: pytest.TempPathFactory, parts: list[str], absolute: bool, key: tuple[object, ...]
) -> None:
    root = (tmp_path_factory.getbasetemp() / "policy-root").resolve()
    root.mkdir(exist_ok=True)
    value = "/".join(parts)
    if absolute:
        value = str(root) + "/" + value
    doc: dict[str, Any] = {"robot": {"builtin": "panda"}, "tasks": [{"name": "t", "trajectory": {}}]}
    node: Any = doc
    for k in key[:-1]:
        node = node[k]
    node[key[-1]] = value
    text = yaml.safe_dump(doc)
    # the independent truth: lexical normalisation (no symlinks under this root)
    target = os.path.normpath(os.path.join(root, value))
    inside = os.path.commonpath([target, str(root)]) == str(root)
    policy = UploadPolicy(True, root)
    if inside:
        assert policy.check(text) == root
    else:
        with pytest.raises(PermissionDenied) as exc:
            policy.check(text)
        assert ".".join(map(str, key)) in str(exc.value)
    with pytest.raises(PermissionDenied):  # uploads off: refused whatever it names
        UploadPolicy(False, root).check(text)
    with pytest.raises(PermissionDenied):  # no model dir: no file at all
        UploadPolicy(True, None).check(text)
