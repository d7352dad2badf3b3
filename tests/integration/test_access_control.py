"""The shipped ACL config over TLS with user/password: only the DWA commands, only the planner plans.

Certificates (X.509 v3, SAN IP:127.0.0.1) are generated here, in the test's tmp dir.
"""

from __future__ import annotations

import datetime
import ipaddress
import math
import time
from pathlib import Path

import pytest

from messages import PlanReply, PlanRequest, Twist
from services.common import (
    LATEST,
    Service,
    SessionTimeout,
    declare_publisher,
    declare_service,
    query,
    subscribe,
)
from services.common.config import ZenohSettings

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
ACL_CONFIG = ROOT / "services" / "common" / "config" / "router-acl.json5"
USERS = dict(line.split(":", 1) for line in (ACL_CONFIG.parent / "users.txt").read_text().split())


def make_certs(d: Path) -> dict[str, Path]:
    """A throw-away CA, a router certificate for 127.0.0.1 / localhost, a client certificate (CN dwa)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.UTC)
    valid = dict(
        not_valid_before=now - datetime.timedelta(minutes=5), not_valid_after=now + datetime.timedelta(days=1)
    )

    def builder(subject: str, issuer: x509.Name, key) -> x509.CertificateBuilder:
        b = x509.CertificateBuilder().subject_name(
            x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)])
        )
        b = b.issuer_name(issuer).public_key(key.public_key()).serial_number(x509.random_serial_number())
        return b.not_valid_before(valid["not_valid_before"]).not_valid_after(valid["not_valid_after"])

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "agv-nav test CA")])
    ca = (
        builder("agv-nav test CA", ca_name, ca_key)
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_cert_sign=True,
                crl_sign=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .sign(ca_key, hashes.SHA256())
    )

    def pem_key(k) -> bytes:
        return k.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )

    def leaf(cn: str, usage, san: bool) -> tuple[bytes, bytes]:
        key = ec.generate_private_key(ec.SECP256R1())
        b = builder(cn, ca_name, key)
        if san:
            names = [x509.IPAddress(ipaddress.ip_address("127.0.0.1")), x509.DNSName("localhost")]
            b = b.add_extension(x509.SubjectAlternativeName(names), critical=False)
        b = b.add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        cert = b.add_extension(x509.ExtendedKeyUsage([usage]), critical=False).sign(ca_key, hashes.SHA256())
        assert cert.version == x509.Version.v3
        return cert.public_bytes(serialization.Encoding.PEM), pem_key(key)

    paths = {name: d / name for name in ("ca.pem", "router.pem", "router.key", "dwa.pem", "dwa.key")}
    paths["ca.pem"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    cert, key = leaf("router", ExtendedKeyUsageOID.SERVER_AUTH, san=True)
    paths["router.pem"].write_bytes(cert)
    paths["router.key"].write_bytes(key)
    cert, key = leaf("dwa", ExtendedKeyUsageOID.CLIENT_AUTH, san=False)
    paths["dwa.pem"].write_bytes(cert)
    paths["dwa.key"].write_bytes(key)
    return {"ca": paths["ca.pem"], "cert": paths["router.pem"], "key": paths["router.key"],
            "client_cert": paths["dwa.pem"], "client_key": paths["dwa.key"]}  # fmt: skip


@pytest.fixture
def secure_router(launcher, tmp_path):
    certs = make_certs(tmp_path)
    args = ["--config", str(ACL_CONFIG), "--listen", "tls/127.0.0.1:0", "--tls-cert", str(certs["cert"]),
            "--tls-key", str(certs["key"])]  # fmt: skip
    endpoint = launcher.start("router", "router", *args, stdout_pipe=True).locator()
    assert endpoint.startswith("tls/127.0.0.1:")
    return endpoint, certs["ca"]


def as_user(name: str, endpoint: str, ca: Path, password: str | None = None, **kw) -> Service:
    settings = ZenohSettings(
        connect=(endpoint,), user=name, password=password or USERS[name], tls_root_ca=str(ca), **kw
    )
    return Service(name, settings=settings, signals=False)


def wait_until(pred, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def test_only_the_dwa_identity_can_command_the_robot(secure_router):
    endpoint, ca = secure_router
    with (
        as_user("sim", endpoint, ca) as sim,
        as_user("dwa", endpoint, ca) as dwa,
        as_user("operator", endpoint, ca) as op,
        as_user("planner", endpoint, ca) as pl,
    ):
        received: list[Twist] = []
        subscribe(
            sim.session, sim.keys.cmd_vel("agv1"), Twist, received.append, sim.rejections, keys=sim.keys
        )
        intruders = [declare_publisher(s.session, s.keys.cmd_vel("agv1"), Twist, LATEST) for s in (op, pl)]
        legit = declare_publisher(dwa.session, dwa.keys.cmd_vel("agv1"), Twist, LATEST)
        k = 0
        # publish until the DWA's commands flow, then keep the intruders sending for a while
        while not any(t.v == 0.25 for t in received) and k < 500:
            for p in intruders:
                p.put(Twist(stamp_ns=k, robot_id="agv1", v=1.0, w=0.5))
            legit.put(Twist(stamp_ns=k, robot_id="agv1", v=0.25, w=0.0))
            k += 1
            time.sleep(0.01)
        for j in range(50):
            for p in intruders:
                p.put(Twist(stamp_ns=k + j, robot_id="agv1", v=1.0, w=0.5))
            # and the raw way, bypassing our helpers
            op.session.put(
                op.keys.cmd_vel("agv1"), b"\x84\xa8stamp_ns\x00\xa8robot_id\xa4agv1\xa1v\x01\xa1w\x00"
            )

        # the last legitimate command marks the end; repeated, as LATEST is a DROP publisher
        def marked() -> bool:
            legit.put(Twist(stamp_ns=10**6, robot_id="agv1", v=0.25, w=0.0, step=7))
            return any(t.step == 7 for t in received)

        assert wait_until(marked)
        assert received and {t.v for t in received} == {0.25}  # nothing from the operator or the planner
        assert not sim.rejections.counts()


def test_only_the_traffic_identity_can_publish_reservations(secure_router):
    from messages.traffic import Grant, TrafficState

    endpoint, ca = secure_router
    with (
        as_user("dwa", endpoint, ca) as dwa,
        as_user("traffic", endpoint, ca) as tr,
        as_user("operator", endpoint, ca) as op,
        as_user("sim", endpoint, ca) as sim,
    ):
        received: list[TrafficState] = []
        subscribe(dwa.session, dwa.keys.traffic(), TrafficState, received.append, dwa.rejections)
        forged = TrafficState(stamp_ns=1, step=3, grants=[Grant(robot_id="agv1", cells=[(5, 5)])])
        intruders = [declare_publisher(s.session, s.keys.traffic(), TrafficState) for s in (op, sim)]
        legit = declare_publisher(tr.session, tr.keys.traffic(), TrafficState)

        def marked() -> bool:  # the traffic layer's own state arrives
            for p in intruders:
                p.put(forged)
            legit.put(TrafficState(stamp_ns=2, step=7))
            return any(m.step == 7 for m in received)

        assert wait_until(marked)
        assert received and {m.step for m in received} == {7}  # a forged grant never reached the DWA


def test_only_the_planner_identity_can_answer_plan_requests(secure_router):
    endpoint, ca = secure_router
    req = PlanRequest(robot_id="agv1", start=(1.5, 1.5), goal=(3.5, 1.5))

    def fake(r: PlanRequest) -> PlanReply:
        return PlanReply(ok=False, code="no_path", reason="impostor")

    def real(r: PlanRequest) -> PlanReply:
        return PlanReply(ok=False, code="goal_occupied", reason="the planner")

    def err(code: str, reason: str) -> PlanReply:
        return PlanReply(ok=False, code=code, reason=reason)

    with as_user("dwa", endpoint, ca) as dwa, as_user("operator", endpoint, ca) as op:
        declare_service(op.session, op.keys.planner_plan(), PlanRequest, fake, op.rejections, err)
        time.sleep(0.3)
        assert (
            query(dwa.session, dwa.keys.planner_plan(), req, PlanReply, timeout=1.0) is None
        )  # nobody answers
        with as_user("planner", endpoint, ca) as pl:
            declare_service(pl.session, pl.keys.planner_plan(), PlanRequest, real, pl.rejections, err)
            reply = None
            for _ in range(50):
                reply = query(dwa.session, dwa.keys.planner_plan(), req, PlanReply, timeout=1.0)
                if reply is not None:
                    break
                time.sleep(0.05)
            assert reply is not None and reply.reason == "the planner"


def test_wrong_or_missing_credentials_are_refused(secure_router):
    endpoint, ca = secure_router
    with pytest.raises(SessionTimeout):
        with as_user("operator", endpoint, ca, password="not-the-password", connect_timeout=1.0):
            pass
    with pytest.raises(SessionTimeout):
        with Service(
            "anon",
            settings=ZenohSettings(connect=(endpoint,), tls_root_ca=str(ca), connect_timeout=1.0),
            signals=False,
        ):
            pass
    with pytest.raises(SessionTimeout):  # right password, but no TLS trust anchor
        with Service(
            "notls",
            settings=ZenohSettings(
                connect=(endpoint,), user="dwa", password=USERS["dwa"], connect_timeout=1.0
            ),
            signals=False,
        ):
            pass


def test_the_simulated_agv_does_not_move_from_an_intruders_commands(secure_router, launcher):
    from messages import Odometry
    from services.common import subscribe_latest

    endpoint, ca = secure_router
    launcher.start(
        "sim",
        "sim",
        "--realtime",
        "--connect",
        endpoint,
        "--tls-root-ca",
        str(ca),
        "--user",
        "sim",
        "--password",
        USERS["sim"],
    )
    with as_user("operator", endpoint, ca) as op, as_user("dwa", endpoint, ca) as dwa:
        _, odom = subscribe_latest(op.session, op.keys.odom("agv1"), Odometry, op.rejections, keys=op.keys)
        # the first test of a clean clone: the simulator compiles the planner's kernels for its
        # start heading first (minutes on a loaded 2-core machine); slowness is not the failure here
        start = odom.wait_for(lambda o: True, timeout=300.0)
        assert start is not None, launcher.dump()
        intruder = declare_publisher(op.session, op.keys.cmd_vel("agv1"), Twist, LATEST)
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:  # 3 s of full-speed commands from the wrong identity
            intruder.put(Twist(stamp_ns=time.time_ns(), robot_id="agv1", v=1.0, w=0.3))
            time.sleep(0.02)
        still = odom.get()
        assert still is not None and still.stamp_ns > start.stamp_ns
        assert (still.x, still.y, still.theta, still.v) == pytest.approx(
            (start.x, start.y, start.theta, 0.0), abs=1e-9
        )
        legit = declare_publisher(dwa.session, dwa.keys.cmd_vel("agv1"), Twist, LATEST)
        t_end = time.monotonic() + 20.0
        moved = None
        while (
            time.monotonic() < t_end and moved is None
        ):  # the same commands from the DWA identity do move it
            legit.put(Twist(stamp_ns=time.time_ns(), robot_id="agv1", v=1.0, w=0.0))
            o = odom.get()
            if o is not None and o.v > 0.0 and math.hypot(o.x - start.x, o.y - start.y) > 0.01:
                moved = o
            time.sleep(0.02)
        assert moved is not None


def test_mutual_tls_admits_only_clients_with_a_certificate(launcher, tmp_path):
    certs = make_certs(tmp_path)
    args = ["--listen", "tls/127.0.0.1:0", "--tls-cert", str(certs["cert"]), "--tls-key", str(certs["key"]),
            "--tls-root-ca", str(certs["ca"]), "--mtls"]  # fmt: skip
    endpoint = launcher.start("router", "router", *args, stdout_pipe=True).locator()
    ok = ZenohSettings(connect=(endpoint,), tls_root_ca=str(certs["ca"]), tls_cert=str(certs["client_cert"]),
                       tls_key=str(certs["client_key"]), connect_timeout=10.0)  # fmt: skip
    with Service("dwa", settings=ok, signals=False) as s:
        assert s.session is not None
    no_cert = ZenohSettings(connect=(endpoint,), tls_root_ca=str(certs["ca"]), connect_timeout=1.0)
    with pytest.raises(SessionTimeout):
        with Service("anon", settings=no_cert, signals=False):
            pass
