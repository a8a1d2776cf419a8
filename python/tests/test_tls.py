"""A coordinator over TLS, as coordctl reaches it: the CA to trust given by file."""

import subprocess

import pytest

import goodbody
from conftest import Coordinator


@pytest.fixture
def tls_coordinator(tmp_path):
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                    "-nodes", "-keyout", str(key), "-out", str(cert), "-days", "1", "-subj", "/CN=localhost",
                    "-addext", "subjectAltName=DNS:localhost",
                    "-addext", "basicConstraints=critical,CA:FALSE"], check=True, capture_output=True)
    c = Coordinator(tmp_path, ["--tls-cert", str(cert), "--tls-key", str(key)])
    c.url = c.url.replace("http://127.0.0.1", "https://localhost")
    c.ca = cert
    yield c
    c.stop()


def test_tls_with_the_ca_given_and_refused_without_it(cli, tls_coordinator, tiny):
    c = tls_coordinator
    cli.run("submit", tiny, *c.auth(), "--tls-ca", c.ca)
    campaign = goodbody.open(c.url, token_file=c.token_file, tls_ca=c.ca)
    assert campaign.status()["jobs"] == cli.json("status", *c.auth(), "--tls-ca", c.ca)["jobs"]
    assert campaign.status()["jobs"]["pending"] > 100
    # Without the CA, the certificate is not trusted: the command line's refusal.
    with pytest.raises(goodbody.Error) as e:
        goodbody.open(c.url, token_file=c.token_file).status()
    assert str(e.value) == cli.error("status", *c.auth())
    # A CA file that is not there is named.
    with pytest.raises(goodbody.Error) as e:
        goodbody.open(c.url, token_file=c.token_file, tls_ca=c.dir / "no-such.pem")
    assert str(e.value) == cli.error("status", *c.auth(), "--tls-ca", c.dir / "no-such.pem")
