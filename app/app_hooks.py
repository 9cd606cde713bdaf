"""Server hooks of the app directory (Bokeh calls ``on_server_loaded`` once, at server start).

Tornado refuses a query of more than 1,000 arguments with a bare "400 Bad Request" and no page
(its default ``ParseUrlEncodedConfig.max_arguments``). A link is already bounded by Tornado's
64 KB header limit, so every link that fits it is let through to the app instead, which says in
a notice what it ignored.
"""
import tornado.httputil as httputil

#: More than a 64 KB request line can hold ("a&" is 2 bytes): every link reaches the app.
MAX_QUERY_ARGUMENTS = 40_000


def on_server_loaded(server_context):
    config = httputil.ParseBodyConfig()
    config.urlencoded.max_arguments = MAX_QUERY_ARGUMENTS
    httputil.set_parse_body_config(config)
