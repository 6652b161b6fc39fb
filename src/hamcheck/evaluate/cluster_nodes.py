"""The local cluster's scheduler and workers: Dask's own, without an HTTP server.

Dask starts one on every scheduler and worker even with the dashboard off (its health,
prometheus and info routes, on :8787 for the scheduler), unauthenticated and outside the TLS
that guards the cluster's comms. A split eval run reads nothing from it. Its own module
because a nanny's worker process imports its class by name, and :mod:`hamcheck.evaluate.cluster`
must import without ``distributed`` (the cluster extra).
"""

from __future__ import annotations

from distributed import Scheduler, Worker
from distributed.http.routing import RoutingApplication
from tornado.httpserver import HTTPServer


class _NoHTTP:
    def start_http_server(self, routes, dashboard_address, default_port=0, ssl_options=None):
        # What Dask's code reads of it, an application and a server that never listens
        # (closing stops nothing); no "dashboard" service, so no dashboard link.
        self.http_application = RoutingApplication([])
        self.http_server = HTTPServer(self.http_application)


class QuietScheduler(_NoHTTP, Scheduler):
    """A Dask scheduler with no HTTP server."""


class QuietWorker(_NoHTTP, Worker):
    """A Dask worker with no HTTP server."""
