openapi: 3.1.0
info:
  title: sphonic
  version: "1"
  summary: Simulate sound with particles (SPH) and lumped masses, as a service.
  description: |
    POST a scene to start a run, follow its pressure probes live over a WebSocket, and
    download the whole run as an MCAP file (Foxglove opens the URL directly; Python reads it
    with the `mcap` package, see api/examples/client.py).

    Scenes are TOML or JSON in the format of api/scene.schema.json. SPH runs queue for the
    one GPU worker (they run on `sph-cpu` where no GPU solver is available); lumped runs go
    to a pool of CPU workers and run beside them.

    Every error is an RFC 9457 problem (`application/problem+json`) whose `type` is
    `urn:sphonic:problem:<slug>`; scene errors list every problem in `errors`, each naming
    its field. When the server has a token, every request but `/healthz` and `/readyz`
    (and `/metrics` under `--open-metrics`), the web page (`/`, `/assets/*`, `/docs/api`) and
    this document (`/v1/openapi.yaml`, `/v1/openapi.json`) needs
    `Authorization: Bearer <token>` (the scheme in any case; 401 otherwise). A browser's
    WebSocket, which cannot set that header, may instead offer the subprotocols `sphonic`
    and `bearer.<the token, base64url>`; the server answers `sphonic`. A browser's download
    and Foxglove, which cannot send a header at all, use a signed link instead: `POST
    /v1/runs/{id}/links` gives URLs that read that run without the token until they expire.
    A server may hold several named tokens (`--tokens-file`); each name has its own quota of
    queued runs. A server without tokens counts runs per client address (behind
    `--trusted-proxy`, the address the proxy forwarded for). A request whose
    `Host` is not one the server answers to (on loopback: localhost, 127.0.0.1, ::1) gets 403
    `host-not-allowed`; one from a web page whose `Origin` is neither the server's own nor
    allowed (`--allow-origin`; `--allow-read-origin` to read only, by default
    https://app.foxglove.dev) gets 403 `origin-not-allowed`. This document
    is the source of truth:
    a test checks that the router serves exactly these routes.
servers:
  - url: http://127.0.0.1:8080
paths:
  /v1/runs:
    post:
      operationId: createRun
      summary: Submit a scene; the run is queued.
      parameters:
        - name: backend
          in: query
          description: Solver implementation; `auto` picks the best for the scene's method.
          schema: {type: string, enum: [auto, lumped, sph-cpu, sph-gpu, fdtd], default: auto}
        - name: max_attempts
          in: query
          description: |
            Attempts in all: a run that a crash or shutdown interrupts is requeued as a new
            run (`attempt` + 1, `retry_of`) while attempts are left, at the front of its queue.
          schema: {type: integer, minimum: 1, maximum: 5, default: 2}
        - name: Idempotency-Key
          in: header
          description: A retried POST with the same key and scene returns the same run.
          schema: {type: string, minLength: 1, maxLength: 255}
      requestBody:
        required: true
        description: |
          A scene; the format follows Content-Type. Without one, or as `text/plain`,
          `application/octet-stream` or `application/x-www-form-urlencoded` (what
          `curl --data-binary @scene.toml` sends), it is sniffed: JSON if it starts with `{`.
        content:
          application/toml:
            # The data the TOML document holds (TOML has no null: a null key is left out).
            schema: {$ref: "scene.schema.json"}
            example: |
              version = 1
              name = "my-tube"
              method = "lumped"
              duration = 0.05

              [tube]
              length = 1.0
              area = 1e-4
              left = { kind = "open" }
              right = { kind = "open" }

              [lumped]
              masses = 300

              [[excitation]]
              kind = "impulse"
              at = 0.2372
              pressure = 1000.0

              [[probes]]
              name = "near-end"
              at = 0.95
          application/json:
            schema: {$ref: "scene.schema.json"}
            example: {version: 1, name: my-tube, method: lumped, duration: 0.05, tube: {length: 1.0, area: 1.0e-4, left: {kind: open}, right: {kind: open}}, lumped: {masses: 300}, excitation: [{kind: impulse, at: 0.2372, pressure: 1000.0}], probes: [{name: near-end, at: 0.95}]}
      responses:
        "202":
          description: Queued (or, with a reused Idempotency-Key, the earlier run).
          headers:
            Location: {description: The run's URL., schema: {type: string}}
            Idempotent-Replayed: {description: "`true` when this is an earlier run.", schema: {type: string}}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Run"}
          links:
            GetRun:
              operationId: getRun
              parameters: {id: "$response.body#/id"}
              description: The run's state and progress.
            StreamProbes:
              operationId: streamProbes
              parameters: {id: "$response.body#/id"}
              description: Its probes, live.
            GetResult:
              operationId: getResult
              parameters: {id: "$response.body#/id"}
              description: Its run file, once it has ended.
            CancelRun:
              operationId: cancelRun
              parameters: {id: "$response.body#/id"}
              description: Stop it.
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
        "413": {$ref: "#/components/responses/Problem"}
        "415": {$ref: "#/components/responses/Problem"}
        "422": {$ref: "#/components/responses/Problem"}
        "429": {$ref: "#/components/responses/Problem"}
        "503": {$ref: "#/components/responses/Problem"}
        "507": {$ref: "#/components/responses/Problem"}
    get:
      operationId: listRuns
      summary: Runs, newest first, filtered, in pages.
      parameters:
        - {name: state, in: query, schema: {$ref: "#/components/schemas/RunState"}}
        - {name: method, in: query, schema: {type: string, enum: [lumped, sph, fdtd]}}
        - {name: scene, in: query, description: Scene name., schema: {type: string}}
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 200, default: 50}}
        - {name: cursor, in: query, description: "`next_cursor` of the previous page.", schema: {type: string, pattern: "^[0-9]{1,18}$"}}
      responses:
        "200":
          description: One page.
          content:
            application/json:
              schema:
                type: object
                required: [runs, next_cursor]
                properties:
                  runs: {type: array, items: {$ref: "#/components/schemas/Run"}}
                  next_cursor: {type: [string, "null"]}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
  /v1/runs/{id}:
    parameters:
      - $ref: "#/components/parameters/RunId"
    get:
      operationId: getRun
      parameters:
        - $ref: "#/components/parameters/SignedLink"
      summary: A run's state, progress, queue position, error or divergence diagnosis.
      responses:
        "200":
          description: The run.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Run"}
          links:
            StreamProbes:
              operationId: streamProbes
              parameters: {id: "$response.body#/id"}
            GetResult:
              operationId: getResult
              parameters: {id: "$response.body#/id"}
              description: Once `state` is final (`links.result` is then present).
            GetProbeWav:
              operationId: getProbeWav
              parameters: {id: "$response.body#/id"}
              description: One probe as WAV, once the run has ended.
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
        "404": {$ref: "#/components/responses/Problem"}
    delete:
      operationId: deleteRun
      summary: Delete a run that has ended, with its run file.
      description: |
        The run's record, its MCAP file and its probe log go; later requests for it get 404.
        A queued or running run is refused (409 `run-active`): cancel it first. Retention
        (`sphonic serve --keep-days`, `--max-disk`) deletes ended runs the same way. A retry
        keeps the id of the attempt it retried in `retry_of` after that attempt is deleted.
      responses:
        "204":
          description: Deleted.
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
        "404": {$ref: "#/components/responses/Problem"}
        "409": {$ref: "#/components/responses/Problem"}
  /v1/runs/{id}/cancel:
    parameters:
      - $ref: "#/components/parameters/RunId"
    post:
      operationId: cancelRun
      summary: Cancel a queued run (at once) or a running one (at its next solver step).
      description: A cancelled running run keeps its partial MCAP file.
      responses:
        "200":
          description: The run was queued and is now cancelled.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Run"}
        "202":
          description: The run is running; it stops at its next step (`cancel_requested`), or,
            where a worker in another process holds it (a shared store), at that worker's
            next heartbeat.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Run"}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
        "404": {$ref: "#/components/responses/Problem"}
        "409": {$ref: "#/components/responses/Problem"}
  /v1/runs/{id}/links:
    parameters:
      - $ref: "#/components/parameters/RunId"
    post:
      operationId: createRunLinks
      summary: Signed, expiring URLs that read the run without the token.
      description: |
        For what cannot send `Authorization`: a browser's download link or WebSocket, and
        Foxglove opening `links.result` by URL (`https://app.foxglove.dev/?ds=remote-file&ds.url=…`).
        Each URL reads this run only (its record, `result.mcap`, `probes` and `wav/{probe}`,
        GET only) until `expires_at`. They carry `expires`, `key` (the token's name) and
        `signature` (HMAC-SHA256 under the caller's token); replacing or removing that token
        ends its links. The paths are on this server (resolve them against its URL); every
        node with the same tokens takes them. On a server without tokens the links are the
        plain paths and `signed` is false.
      parameters:
        - {name: expires_in, in: query, description: "Seconds the links live (at most a week).", schema: {type: integer, minimum: 1, maximum: 604800, default: 3600}}
      responses:
        "200":
          description: The links.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RunLinks"}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
        "404": {$ref: "#/components/responses/Problem"}
  /v1/runs/{id}/result.mcap:
    parameters:
      - $ref: "#/components/parameters/RunId"
    get:
      operationId: getResult
      summary: The run file (MCAP); while the run goes, its closed chunks so far.
      description: |
        Single byte ranges (`bytes=a-b`, `bytes=a-`, `bytes=-n`) answer 206; several ranges
        are answered with the whole file. `If-None-Match` answers 304, `If-Range` with a stale
        ETag gives the whole file. CORS headers let a browser app (Foxglove) read it.
        A run that was interrupted or cancelled serves its partial file.
        While a run goes, the file up to its last closed chunk (one closes every second):
        `X-Sphonic-Complete: false`, `Cache-Control: no-store` and a weak ETag (If-Range
        never matches it), a prefix of the finished file that MCAP stream readers
        tolerating a missing footer take. 409 `run-not-finished`
        while it is queued or before its first chunk closes. A node that does not record
        the run (an API node beside `sphonic worker`s) passes the request on to the one
        that does, at the URL it advertises, and its answer back; 409 when that node
        cannot be reached (the file is there once the run ends).
      parameters:
        - $ref: "#/components/parameters/SignedLink"
        - {name: Range, in: header, schema: {type: string}}
        - {name: If-None-Match, in: header, schema: {type: string}}
        - {name: If-Range, in: header, schema: {type: string}}
      responses:
        "200":
          description: The whole file (while the run goes, its closed chunks).
          headers:
            ETag: {schema: {type: string}}
            X-Sphonic-Complete:
              description: "`false` while the run goes: the file is a prefix of the finished one."
              schema: {type: string, enum: ["false"]}
            Accept-Ranges: {schema: {type: string, const: bytes}}
            Content-Length: {schema: {type: integer}}
          content:
            application/octet-stream:
              schema: {type: string, format: binary}
        "206":
          description: The requested range.
          headers:
            Content-Range: {schema: {type: string}}
          content:
            application/octet-stream:
              schema: {type: string, format: binary}
        "304": {description: Not modified (If-None-Match matched).}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
        "404": {$ref: "#/components/responses/Problem"}
        "409": {$ref: "#/components/responses/Problem"}
        "416": {$ref: "#/components/responses/Problem"}
  /v1/runs/{id}/probes:
    parameters:
      - $ref: "#/components/parameters/RunId"
    get:
      operationId: streamProbes
      summary: The run's probe samples over a WebSocket (upgrade).
      description: |
        JSON text messages, each with `seq`:
        `{"type":"start","seq":from,"run":id,"state":..,"probes":[names],"every":n}`, then
        `{"type":"sample","seq":k,"t":s,"probes":{"<name>":<the /probes/<name> MCAP message>}}`
        for frames k = from, from+1, … (only k % every == 0), interleaved with
        `{"type":"heartbeat","seq":next}` when idle and `{"type":"lagged","seq":next,"skipped":n}`
        when the client fell more than the server's lag allowance behind the live head, and
        finally `{"type":"status","seq":frames,"state":..,"run":<Run>}`, after which the server
        closes with 1000. A late client gets every recorded frame first; reconnect with
        `from_seq` = last seq + 1 to resume with no gap and no duplicate. A queued run's
        stream waits for it to start. A server shutdown closes with 1001.
      parameters:
        - $ref: "#/components/parameters/SignedLink"
        - {name: probes, in: query, description: Comma-separated probe names (default all)., schema: {type: string}}
        - {name: every, in: query, description: Send frames with seq % every == 0., schema: {type: integer, minimum: 1, maximum: 4294967296, default: 1}}
        - {name: from_seq, in: query, description: First frame to send., schema: {type: integer, minimum: 0, maximum: 9223372036854775807, default: 0}}
      responses:
        "101": {description: Switching to the WebSocket protocol.}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
        "404": {$ref: "#/components/responses/Problem"}
        "426": {$ref: "#/components/responses/Problem"}
        "503": {$ref: "#/components/responses/Problem"}
  /v1/runs/{id}/wav/{probe}:
    parameters:
      - $ref: "#/components/parameters/RunId"
      - {name: probe, in: path, required: true, description: "A probe's name (the scene's `probes[].name`).", schema: {type: string}}
    get:
      operationId: getProbeWav
      summary: One probe of an ended run as a WAV file, to listen to.
      description: |
        Mono, 32-bit float, at the probe's sample rate (a whole number of hertz, else 422
        `no-wav`), the samples the pressures p − p0 in Pa as the run file holds them; the
        same file as `sphonic report --wav`. A cancelled or failed run gives what it recorded.
      parameters:
        - $ref: "#/components/parameters/SignedLink"
        - {name: normalize, in: query, description: "Scale to a peak of 0.99 for listening (the scale, per pascal, in `X-Sphonic-Scale`).", schema: {type: boolean, default: false}}
      responses:
        "200":
          description: The WAV file.
          headers:
            X-Sphonic-Scale: {description: Sample value per pascal (1 unless normalized)., schema: {type: number}}
          content:
            audio/wav:
              schema: {type: string, format: binary}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
        "404": {$ref: "#/components/responses/Problem"}
        "409": {$ref: "#/components/responses/Problem"}
        "422": {$ref: "#/components/responses/Problem"}
  /v1/openapi.yaml:
    get:
      operationId: openapiYaml
      summary: This document (open on a server with a token). `/docs/api` renders it.
      responses:
        "200":
          description: The OpenAPI 3.1 document the router is tested against.
          content:
            application/yaml:
              schema: {type: string}
        "403": {$ref: "#/components/responses/Problem"}
  /v1/openapi.json:
    get:
      operationId: openapiJson
      summary: This document as JSON.
      responses:
        "200":
          description: The same document, converted to JSON.
          content:
            application/json:
              schema: {type: object}
        "403": {$ref: "#/components/responses/Problem"}
  /v1/scene.schema.json:
    get:
      operationId: sceneSchema
      summary: The scene format's JSON Schema (api/scene.schema.json; open on a server with a token).
      description: "What this document's `$ref: scene.schema.json` names, beside it."
      responses:
        "200":
          description: The JSON Schema (draft 2020-12).
          content:
            application/schema+json:
              schema: {type: object}
        "403": {$ref: "#/components/responses/Problem"}
  /v1/scenes:
    get:
      operationId: listScenes
      summary: The bundled scenes, with what each shows, its cost estimate and its text.
      responses:
        "200":
          description: Bundled scenes.
          content:
            application/json:
              schema:
                type: object
                required: [scenes]
                properties:
                  scenes:
                    type: array
                    items:
                      type: object
                      required: [name, method, dims, description, estimate, source]
                      properties:
                        name: {type: string}
                        method: {type: string}
                        dims: {type: integer}
                        description: {type: string}
                        estimate: {$ref: "#/components/schemas/Estimate"}
                        source: {type: string, description: The scene's TOML text.}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
  /v1/scenes/check:
    post:
      operationId: checkScene
      summary: Validate a scene and estimate its cost, without running it.
      parameters:
        - name: backend
          in: query
          schema: {type: string, enum: [auto, lumped, sph-cpu, sph-gpu, fdtd], default: auto}
      requestBody:
        required: true
        description: A scene, as for createRun (the same format rules).
        content:
          application/toml:
            # The data the TOML document holds (TOML has no null: a null key is left out).
            schema: {$ref: "scene.schema.json"}
            example: |
              version = 1
              name = "my-tube"
              method = "lumped"
              duration = 0.05

              [tube]
              length = 1.0
              area = 1e-4
              left = { kind = "open" }
              right = { kind = "open" }

              [lumped]
              masses = 300

              [[excitation]]
              kind = "impulse"
              at = 0.2372
              pressure = 1000.0

              [[probes]]
              name = "near-end"
              at = 0.95
          application/json:
            schema: {$ref: "scene.schema.json"}
            example: {version: 1, name: my-tube, method: lumped, duration: 0.05, tube: {length: 1.0, area: 1.0e-4, left: {kind: open}, right: {kind: open}}, lumped: {masses: 300}, excitation: [{kind: impulse, at: 0.2372, pressure: 1000.0}], probes: [{name: near-end, at: 0.95}]}
      responses:
        "200":
          description: Valid. `runnable` is false when it exceeds this server's limits.
          content:
            application/json:
              schema:
                type: object
                required: [valid, runnable, name, method, backend, warnings, limit_errors, estimate]
                properties:
                  valid: {type: boolean, const: true}
                  runnable: {type: boolean}
                  name: {type: string}
                  method: {type: string}
                  backend: {type: string}
                  warnings: {type: array, items: {type: string}}
                  limit_errors: {type: array, items: {$ref: "#/components/schemas/FieldError"}}
                  estimate: {$ref: "#/components/schemas/Estimate"}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
        "413": {$ref: "#/components/responses/Problem"}
        "415": {$ref: "#/components/responses/Problem"}
        "422": {$ref: "#/components/responses/Problem"}
  /healthz:
    get:
      operationId: health
      summary: Liveness, version, workers and queue depths.
      responses:
        "200":
          description: The server answers; `status` is `stopping` during shutdown.
          content:
            application/json:
              schema:
                type: object
                required: [status, version, uptime_seconds, workers, queue_depth]
                properties:
                  status: {type: string, enum: [ok, stopping]}
                  version: {type: string}
                  uptime_seconds: {type: number}
                  workers:
                    type: object
                    description: This process's own workers (0 and 0 on an API node that
                      leaves its runs to `sphonic worker` processes).
                    properties: {gpu: {type: integer}, cpu: {type: integer}}
                  queue_depth:
                    type: object
                    properties: {gpu: {type: integer}, cpu: {type: integer}}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
  /readyz:
    get:
      operationId: ready
      summary: Readiness; open, like /healthz, on a server with a token.
      description: |
        200 while the server takes runs, its run store answers and its run folder takes a
        file; 503 `not-ready` otherwise, the problem's detail naming each failing check
        (shutting down, the store, the folder).
      responses:
        "200":
          description: Ready.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties:
                  status: {type: string, enum: [ready]}
        "403": {$ref: "#/components/responses/Problem"}
        "503": {$ref: "#/components/responses/Problem"}
  /metrics:
    get:
      operationId: metrics
      summary: Prometheus text metrics.
      description: |
        `sphonic_queue_depth{queue}`, `sphonic_runs{state}`,
        `sphonic_run_steps_per_second{run}`, `sphonic_websocket_clients`.
      responses:
        "200":
          description: Metrics in the Prometheus text format 0.0.4.
          content:
            text/plain:
              schema: {type: string}
        "401": {$ref: "#/components/responses/Problem"}
        "403": {$ref: "#/components/responses/Problem"}
components:
  parameters:
    RunId:
      name: id
      in: path
      required: true
      description: The run's id (a UUID); anything else is 400.
      schema: {type: string, format: uuid}
    SignedLink:
      name: link
      in: query
      style: form
      explode: true
      description: |
        A signed link's parameters (from `POST /v1/runs/{id}/links`), all three or none:
        they stand in for the token on reads of one run. Malformed ones are 400; on a
        server with tokens a request without the token whose link does not verify, or has
        expired, is 401.
      schema:
        type: object
        required: [expires, key, signature]
        additionalProperties: false
        properties:
          expires: {type: integer, minimum: 0, maximum: 18446744073709551615, description: "Unix seconds."}
          key: {type: string, pattern: "^[A-Za-z0-9._-]{1,64}$", description: "The signing token's name."}
          signature: {type: string, pattern: "^[A-Za-z0-9_-]{42}[AEIMQUYcgkosw048]$", description: "HMAC-SHA256, base64url without padding."}
  responses:
    Problem:
      description: An RFC 9457 problem.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
  schemas:
    RunLinks:
      type: object
      required: [run, signed, expires_at, query, links]
      properties:
        run: {type: string, format: uuid}
        signed: {type: boolean, description: "false on a server without tokens (plain paths)."}
        expires_at: {type: [string, "null"], format: date-time}
        query: {type: [string, "null"], description: "The query the links carry (`expires=…&key=…&signature=…`), to add to other reads of the run."}
        links:
          type: object
          required: [self, result, probes, wav]
          properties:
            self: {type: string}
            result: {type: string}
            probes: {type: string, description: "The WebSocket (ws:// or wss:// on the server's host)."}
            wav: {type: object, additionalProperties: {type: string}, description: "One per probe, by name."}
    RunState:
      type: string
      enum: [queued, running, succeeded, failed, diverged, cancelled, interrupted]
    FieldError:
      type: object
      required: [path, message]
      properties:
        path: {type: string, description: "Field path, as `probes[1].at`; empty for the whole scene."}
        message: {type: string}
    Problem:
      type: object
      required: [type, title, status, detail]
      properties:
        type: {type: string, description: "`urn:sphonic:problem:<slug>`"}
        title: {type: string}
        status: {type: integer}
        detail: {type: string}
        errors: {type: array, items: {$ref: "#/components/schemas/FieldError"}}
    Estimate:
      type: object
      description: Cost of a scene before running it.
      properties:
        method: {type: string}
        elements: {type: integer}
        element_name: {type: string}
        dims: {type: integer}
        dt: {type: number}
        steps: {type: integer}
        memory_bytes: {type: integer}
        probe_samples: {type: integer}
        file_bytes: {type: integer, description: "The run file's size before compression, at most (the free-space check takes it)."}
        seconds: {type: number, description: Wall time at the assumed throughput.}
        assumed_rate: {type: number}
    Progress:
      type: object
      properties:
        sim_time: {type: number}
        duration: {type: number}
        fraction: {type: number}
        steps: {type: integer}
        steps_per_second: {type: number}
        elapsed: {type: number}
        eta: {type: [number, "null"]}
    Run:
      type: object
      required: [id, scene, method, backend, queue, state, created_at, links, attempt, max_attempts]
      properties:
        id: {type: string, format: uuid}
        scene: {type: string}
        method: {type: string}
        backend: {type: string, description: Backend asked for.}
        backend_used: {type: [string, "null"], description: "Backend that runs or ran it; null while queued."}
        adapter: {type: [string, "null"], description: Device that ran it.}
        queue: {type: string, enum: [gpu, cpu]}
        state: {$ref: "#/components/schemas/RunState"}
        queue_position: {type: [integer, "null"], description: 1 = next to start; null unless queued.}
        cancel_requested: {type: boolean}
        progress:
          oneOf: [{$ref: "#/components/schemas/Progress"}, {type: "null"}]
        diagnostics:
          description: |
            The last `/diagnostics` record of a running run (step, dt, energies, mass,
            `max_abs_pressure`, `steps_per_second` and the method's figures); null otherwise.
          type: [object, "null"]
        estimate: {$ref: "#/components/schemas/Estimate"}
        created_at: {type: string, format: date-time}
        started_at: {type: [string, "null"], format: date-time}
        finished_at: {type: [string, "null"], format: date-time}
        error: {type: [string, "null"]}
        divergence:
          description: Where and why a diverged run left the method's range.
          type: [object, "null"]
          properties:
            step: {type: integer}
            time: {type: number}
            location: {type: string}
            cause: {type: string}
        summary: {type: [object, "null"], description: The run summary once it ended.}
        attempt: {type: integer}
        max_attempts: {type: integer}
        links:
          type: object
          properties:
            self: {type: string}
            probes: {type: string}
            result: {type: string}
            cancel: {type: string}
            retry: {type: string}
            retry_of: {type: string}
