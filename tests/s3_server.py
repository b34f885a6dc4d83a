"""moto's S3 server for the tests, on 127.0.0.1, answering one request at a time:
`python tests/s3_server.py PORT`.

The job lease relies on conditional writes being atomic (a PUT with If-None-Match: * that succeeds is the only
one), as S3 makes them. moto 5.2 honours the conditions, but its threaded server checks a condition and writes
the object in two steps with no lock between them (moto/s3/responses.py, put_object): two racing creates could
both succeed. Taking the requests one at a time makes each check-and-write one step, as in S3.
"""

from __future__ import annotations

import signal
import sys
import threading

from moto.server import DomainDispatcherApplication, create_backend_app
from werkzeug.serving import run_simple


def serial_app():
    app = DomainDispatcherApplication(create_backend_app)
    lock = threading.Lock()

    def one_at_a_time(environ, start_response):
        with lock:
            body = app(environ, start_response)
            try:
                return [b"".join(body)]  # the whole answer made inside the lock
            finally:
                getattr(body, "close", lambda: None)()

    return one_at_a_time


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    run_simple("127.0.0.1", int(sys.argv[1]), serial_app(), threaded=True)
