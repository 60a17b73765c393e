"""``nftsm app``: a browser app to tune the laws by hand (extra ``nftsm[app]``).

Built on Panel (HoloViz) over a Bokeh server: the controls are generated from the scenario
schema (:mod:`nftsm.app.controls`), every change re-simulates both laws (a 20 s run takes tens of
milliseconds) and updates Bokeh data sources in place, so only the data travel to the browser.
The server binds 127.0.0.1.

Panel is imported only by :func:`serve` and :mod:`nftsm.app.ui`, so importing this package
needs neither Panel nor Bokeh.
"""

from __future__ import annotations

MISSING_EXTRA_MESSAGE = "The web app needs the optional extra: pip install 'nftsm[app]'"


def serve(scenario: str = "paper-sine", *, port: int = 5006, address: str = "127.0.0.1", show: bool = False,
          threaded: bool = False, laws: tuple[str, str] = ("nftsm", "pi_smc")):
    """Serve the app at ``http://address:port/``.

    Parameters
    ----------
    scenario : str
        A shipped scenario name or a TOML path: the settings the controls start from.
    port : int
        TCP port (0: a free one; read it from the returned server's ``port``).
    address : str
        Address to bind; 127.0.0.1 by default.
    show : bool
        Open a browser tab.
    threaded : bool
        Serve from a background thread and return it (``.stop()`` ends it); else block.
    laws : (str, str)
        The two laws compared at start.

    Returns
    -------
    The Panel/Bokeh server (a thread with ``stop()`` when ``threaded``).
    """
    try:
        import panel as pn

        from nftsm.app.ui import create_app
    except ImportError as error:
        raise ImportError(MISSING_EXTRA_MESSAGE) from error
    from nftsm.scenario.schema import load_scenario

    load_scenario(scenario)  # a bad scenario fails here, not in the first session
    origins = [f"{address}:{port}", f"localhost:{port}"] if port else ["*"]
    return pn.serve({"/": lambda: create_app(scenario, laws)}, port=port, address=address, websocket_origin=origins,
                    show=show, threaded=threaded, title="nftsm tuner", verbose=False)
