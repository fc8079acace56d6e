"""The live server fixture itself: it answers on loopback and stops by itself."""


def test_the_live_server_answers_health_on_loopback(server):
    r = server.request("GET", "/api/health")
    assert r.status_code == 200 and r.json()["status"] == "ok"
    assert server.alive()
