"""``app.client.Client`` against the real service on 127.0.0.1, on SQLite and PostgreSQL.

The server is ``live_server`` (uvicorn in a thread, ``tests/dbfixtures.py``) with its
in-process worker switched on, so jobs run as they do under ``motionstyle serve`` and the
client's ``wait`` polls real progress. Waiting is always for a state, never for a time.
"""

from __future__ import annotations

import socket
from datetime import timedelta

import httpx
import pytest

from app.client import (
    ApiError,
    Client,
    ClientError,
    JobFailed,
    NetworkError,
    RequestTimeout,
    WaitTimeout,
)
from app.demo.corpus import demo_corpus
from app.motion import bvh
from app.schemas.jobs import JobRead
from app.schemas.takes import TakeRead
from app.schemas.transfers import TransferRead
from app.schemas.users import UserRead
from app.services.jobs import enqueue_job
from app.services.training import TRAIN_TASK, enqueue_training
from app.settings import Settings
from app.tables.base import utcnow

WAIT_S = 120.0  # an upper bound only: every wait returns as soon as the job has finished


@pytest.fixture
def test_settings(test_settings: Settings) -> Settings:
    """The shared test settings, but with the in-process worker running the jobs."""
    return test_settings.model_copy(update={
        "in_process_worker": True, "worker_poll_interval_s": 0.1, "retrain_interval_s": 0,
    })


@pytest.fixture
def connect(live_server):
    clients: list[Client] = []

    def _connect(user, **kwargs) -> Client:
        c = Client(live_server, user.token, **kwargs)
        clients.append(c)
        return c

    yield _connect
    for c in clients:
        c.close()


@pytest.fixture(scope="module")
def corpus():
    return demo_corpus(n_performers=3)


def test_sign_in_with_a_token(live_server, admin, client_user):
    with Client(live_server, client_user.token) as api:
        me = api.me()
    assert isinstance(me, UserRead)
    assert (me.id, me.name, me.role) == (client_user.id, "client1", "client")
    # the API root works as base_url too
    with Client(f"{live_server}/api/v1/", admin.token, timeout=10) as api:
        assert api.me().role == "admin"
    with Client(live_server, "not-a-token") as api, pytest.raises(ApiError) as err:
        api.me()
    assert (err.value.status, err.value.code) == (401, "invalid_token") and err.value.detail


def test_upload_take_and_define_fragments(connect, admin, client_user, corpus, tmp_path):
    first, second = corpus[0], corpus[1]
    # BVH text, uploaded by a client
    take = connect(client_user).upload_take(first.bvh_text, name="walk one",
                                            performer=first.performer)
    assert isinstance(take, TakeRead) and take.source == "upload"
    assert (take.name, take.performer) == ("walk one", first.performer)
    # a path, uploaded by an admin: the file name becomes the take's name
    path = tmp_path / "second.bvh"
    path.write_text(second.bvh_text)
    admin_api = connect(admin)
    other = admin_api.upload_take(path, performer=second.performer, description="d")
    assert other.name == "second" and other.description == "d"
    assert admin_api.take_bvh(other.id) == path.read_bytes()
    with path.open("rb") as fh:  # a binary file object
        assert admin_api.upload_take(fh, name="from a file").n_frames == other.n_frames
    assert admin_api.get_take(take.id) == take
    assert admin_api.list_takes(performer=first.performer).items == [take]

    made = [admin_api.create_fragment(take.id, start, end, action)
            for start, end, action in first.fragments]
    assert [(f.start, f.end, f.action) for f in made] == list(first.fragments)
    assert all(f.take_id == take.id and f.estimate is not None for f in made)
    whole = admin_api.create_fragment(other.id, None, None, "phrase", whole=True)
    assert (whole.start, whole.end) == (0, other.n_frames)
    listed = admin_api.list_fragments(take_id=take.id, limit=500)
    assert listed.total == len(first.fragments)
    assert admin_api.get_fragment(made[0].id) == made[0]
    motion = admin_api.take_motion(take.id, start=0, end=10)
    assert motion.n_frames == 10 and len(motion.positions) == 10 * motion.n_joints * 3


def test_bad_requests_raise_api_error_with_code_and_detail(connect, admin, expert, corpus):
    api = connect(admin)
    take = api.upload_take(corpus[0].bvh_text)
    with pytest.raises(ApiError) as err:
        api.create_fragment(take.id, 10, 5, "wave")
    assert err.value.status == 422 and err.value.code == "validation_error"
    assert "end (5) must be greater than start (10)" in err.value.detail
    with pytest.raises(ApiError) as err:
        api.start_transfer(take.id, target=(5.0, 0.0, 0.0))
    assert (err.value.status, err.value.code) == (422, "validation_error")
    assert "flow" in err.value.detail
    with pytest.raises(ApiError) as err:
        api.upload_take("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 zero 0\n")
    assert (err.value.status, err.value.code) == (422, "invalid_motion")
    assert "line" in err.value.detail
    with pytest.raises(ApiError) as err:
        api.get_take(2**31 - 1)
    assert (err.value.status, err.value.code) == (404, "not_found")
    assert err.value.url.endswith(f"/api/v1/takes/{2**31 - 1}") and err.value.method == "GET"
    with pytest.raises(ApiError) as err:
        api.run_matching()  # one take without fragments
    assert (err.value.status, err.value.code) == (409, "conflict")
    assert "at least 2 fragments" in err.value.detail
    with pytest.raises(ApiError) as err:
        connect(expert).upload_take(corpus[0].bvh_text)
    assert (err.value.status, err.value.code) == (403, "forbidden")
    assert isinstance(err.value, ClientError)


def test_a_failed_job_raises_job_failed(connect, admin, session_factory):
    with session_factory() as s:  # nothing to train on: the task fails, without retries
        job_id = enqueue_training(s, kind="ridge", created_by_id=admin.id, check_data=False).id
    seen: list[JobRead] = []
    with pytest.raises(JobFailed) as err:
        connect(admin).wait(job_id, timeout=WAIT_S, poll_interval=0.1, on_progress=seen.append)
    failed = err.value.job
    assert failed.id == job_id and failed.status == "failed" and err.value.status == "failed"
    assert err.value.error_type == "Conflict" and "before training" in err.value.error
    assert seen[-1] == failed


def test_wait_times_out_and_a_cancelled_job_raises(connect, admin, session_factory):
    later = utcnow() + timedelta(hours=1)  # queued but not due: no worker takes it
    with session_factory() as s:
        job = enqueue_job(s, TRAIN_TASK, {"kind": "ridge"}, created_by_id=admin.id,
                          scheduled_at=later)
        s.commit()
        job_id = job.id
    api = connect(admin)
    with pytest.raises(WaitTimeout) as err:
        api.wait(job_id, timeout=0.3, poll_interval=0.1)
    assert isinstance(err.value, TimeoutError) and err.value.job.status == "queued"
    assert f"job {job_id}" in str(err.value)
    assert api.cancel_job(job_id).status == "cancelled"
    with pytest.raises(JobFailed) as failed:
        api.wait(job_id, timeout=WAIT_S)
    assert failed.value.status == "cancelled"


def test_network_errors_and_request_timeouts():
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with Client(f"http://127.0.0.1:{port}", "t", timeout=2) as api, \
            pytest.raises(NetworkError):
        api.me()

    def slow(request: httpx.Request) -> httpx.Response:
        raise httpx.ReadTimeout("timed out", request=request)

    with Client("http://motionstyle.test", "t", timeout=0.5,
                transport=httpx.MockTransport(slow)) as api, pytest.raises(RequestTimeout) as err:
        api.me()
    assert isinstance(err.value, TimeoutError) and "0.5 s" in str(err.value)

    def proxy_page(request: httpx.Request) -> httpx.Response:
        return httpx.Response(502, text="<html>Bad Gateway</html>")

    with Client("http://motionstyle.test", "t", transport=httpx.MockTransport(proxy_page)) \
            as api, pytest.raises(ApiError) as err:
        api.me()
    assert (err.value.status, err.value.code) == (502, "http_502")
    assert "Bad Gateway" in err.value.detail


@pytest.mark.slow
def test_transfer_end_to_end(connect, admin, client_user, corpus, tmp_path):
    """Corpus, matching, blends, a model (trained on the machine estimates), a transfer
    waited on with progress reports, and its result downloaded."""
    api = connect(admin)
    take_ids = []
    for item in corpus:
        take = api.upload_take(item.bvh_text, name=item.name, performer=item.performer)
        take_ids.append(take.id)
        for start, end, action in item.fragments:
            api.create_fragment(take.id, start, end, action)

    progress: list[JobRead] = []
    job = api.run_matching(5, idempotency_key="client-test-matching")
    assert api.run_matching(5, idempotency_key="client-test-matching").id == job.id
    done = api.wait(job, timeout=WAIT_S, poll_interval=0.1, on_progress=progress.append)
    assert done.status == "succeeded" and done.progress == 1.0 and done.kind == job.kind
    assert progress and progress[-1] == done
    assert {p.id for p in progress} == {job.id}
    states = [(p.status, p.progress, p.message) for p in progress]
    assert all(a != b for a, b in zip(states, states[1:], strict=False))  # changes only
    assert api.clusters().total == 5

    api.wait(api.generate_blends(12, seed=3), timeout=WAIT_S, poll_interval=0.1)
    blends = api.list_blends(limit=500)
    assert blends.total == 12 and all(b.estimate is not None for b in blends.items)
    estimates = api.list_labels(source="estimate", item_type="blend", limit=500)
    assert estimates.total == 12 and {lb.source for lb in estimates.items} == {"estimate"}

    trained = api.wait(api.train_model(kind="ridge"), timeout=WAIT_S, poll_interval=0.1)
    model = api.active_model()
    assert model is not None and model.kind == "ridge"
    assert connect(client_user).list_models().items == [model]
    assert trained.result is not None

    client = connect(client_user)
    created = client.start_transfer(take_ids[0], target=(1.5, -1.0, 2.0))
    assert created.transfer.take_id == take_ids[0] and created.job.kind == "transfers.run"
    reports: list[JobRead] = []
    transfer = client.wait_transfer(created, timeout=WAIT_S, poll_interval=0.1,
                                    on_progress=reports.append)
    assert isinstance(transfer, TransferRead) and transfer.status == "succeeded"
    assert reports[-1].status == "succeeded" and reports[-1].progress == 1.0
    assert transfer.report is not None and transfer.report.snippets
    assert transfer.target == {"flow": 1.5, "weight": -1.0, "time": 2.0}
    assert [t.id for t in client.list_transfers().items] == [transfer.id]

    path = client.download_transfer(created, tmp_path / "out.bvh")
    assert path.read_bytes() == client.transfer_bvh(transfer.id)
    motion = bvh.parse(path.read_text())
    assert motion.n_frames == transfer.report.output_frames and motion.n_joints == 19
    result = client.get_take(transfer.result_take_id)
    assert result.source == "transfer" and result.n_frames == motion.n_frames
