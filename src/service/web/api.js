// Renders the API document (GET /v1/openapi.json) as a reference page: each operation with
// its parameters, request body and examples, responses and the links to the operations
// that follow it. No library: the document is plain OpenAPI 3.1.
"use strict";

const el = (tag, attrs = {}, ...children) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) if (v !== undefined && v !== null) e.setAttribute(k, v);
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
};

// `code` spans in descriptions; the text otherwise as is.
function prose(text) {
  const p = el("p", { class: "desc" });
  String(text || "").trim().split(/(`[^`]+`)/).forEach((part) => {
    p.append(part.startsWith("`") && part.endsWith("`") && part.length > 1 ? el("code", {}, part.slice(1, -1)) : part);
  });
  return p;
}

function resolve(doc, obj) {
  let o = obj;
  for (let i = 0; o && o.$ref && o.$ref.startsWith("#/") && i < 8; i++) {
    o = o.$ref.slice(2).split("/").reduce((a, k) => (a ? a[k] : undefined), doc);
  }
  return o || obj;
}

function schemaText(s) {
  if (!s) return "";
  if (s.$ref) return s.$ref.split("/").pop();
  if (s.enum) return s.enum.join(" | ");
  const t = Array.isArray(s.type) ? s.type.join(" | ") : s.type || "";
  const extra = [];
  if (s.default !== undefined) extra.push(`default ${JSON.stringify(s.default)}`);
  if (s.minimum !== undefined) extra.push(`≥ ${s.minimum}`);
  if (s.maximum !== undefined) extra.push(`≤ ${s.maximum}`);
  if (s.format) extra.push(s.format);
  return extra.length ? `${t} (${extra.join(", ")})` : t;
}

function operation(doc, path, verb, op, shared) {
  const id = op.operationId || `${verb}-${path}`;
  const sec = el("section", { class: "op", id });
  sec.append(el("h2", {}, el("span", { class: `verb ${verb}` }, verb.toUpperCase()), " ", el("code", { class: "path" }, path)));
  if (op.summary) sec.append(el("p", {}, el("strong", {}, op.summary)));
  if (op.description) sec.append(prose(op.description));
  const params = (shared || []).concat(op.parameters || []).map((p) => resolve(doc, p));
  if (params.length) {
    sec.append(el("h3", {}, "Parameters"), el("table", {},
      el("thead", {}, el("tr", {}, el("th", {}, "name"), el("th", {}, "in"), el("th", {}, "type"), el("th", {}, "description"))),
      el("tbody", {}, ...params.map((p) => el("tr", {},
        el("td", {}, el("code", {}, p.name), p.required ? " *" : ""), el("td", {}, p.in),
        el("td", {}, schemaText(p.schema)), el("td", {}, prose(p.description)))))));
  }
  if (op.requestBody) {
    const body = resolve(doc, op.requestBody);
    sec.append(el("h3", {}, "Request body"));
    if (body.description) sec.append(prose(body.description));
    for (const [type, media] of Object.entries(body.content || {})) {
      sec.append(el("p", {}, el("code", {}, type), media.schema ? ` — ${schemaText(media.schema)}` : ""));
      if (media.example !== undefined) {
        sec.append(el("pre", {}, typeof media.example === "string" ? media.example : JSON.stringify(media.example, null, 2)));
      }
    }
  }
  sec.append(el("h3", {}, "Responses"));
  const rows = [];
  for (const [status, r0] of Object.entries(op.responses || {})) {
    const r = resolve(doc, r0);
    const types = Object.keys(r.content || {}).join(", ");
    const links = Object.entries(r.links || {}).map(([name, l]) => {
      const a = el("a", { href: `#${l.operationId}` }, name);
      return el("span", {}, a, l.description ? ` (${l.description})` : "", " ");
    });
    rows.push(el("tr", {}, el("td", {}, el("code", {}, status)), el("td", {}, prose(r.description)),
      el("td", {}, types), el("td", {}, ...links)));
  }
  sec.append(el("table", {}, el("thead", {}, el("tr", {}, el("th", {}, "status"), el("th", {}, "description"),
    el("th", {}, "content"), el("th", {}, "then"))), el("tbody", {}, ...rows)));
  return sec;
}

async function main() {
  const out = document.getElementById("doc");
  let doc;
  try {
    const r = await fetch("/v1/openapi.json");
    if (!r.ok) throw new Error(`${r.status} ${r.statusText}`);
    doc = await r.json();
  } catch (e) {
    out.replaceChildren(el("p", { class: "error" }, `Cannot load /v1/openapi.json: ${e.message}`));
    return;
  }
  const parts = [el("h1", {}, `${doc.info.title} API v${doc.info.version}`)];
  if (doc.info.summary) parts.push(el("p", {}, el("strong", {}, doc.info.summary)));
  if (doc.info.description) parts.push(prose(doc.info.description));
  const toc = el("nav", { class: "toc" });
  parts.push(el("h2", {}, "Operations"), toc);
  const verbs = ["get", "post", "put", "patch", "delete"];
  for (const [path, item] of Object.entries(doc.paths || {})) {
    for (const verb of verbs) {
      if (!item[verb]) continue;
      const op = item[verb];
      toc.append(el("a", { href: `#${op.operationId}` }, `${verb.toUpperCase().padEnd(7, "\u00a0")}${path} — ${op.summary || ""}`));
      parts.push(operation(doc, path, verb, op, item.parameters));
    }
  }
  const schemas = (doc.components && doc.components.schemas) || {};
  parts.push(el("h2", {}, "Schemas"));
  for (const [name, s] of Object.entries(schemas)) {
    parts.push(el("section", { class: "op", id: `schema-${name}` }, el("h3", {}, name),
      s.description ? prose(s.description) : "", el("pre", {}, JSON.stringify(s, null, 2))));
  }
  out.replaceChildren(...parts);
  if (location.hash) document.getElementById(location.hash.slice(1))?.scrollIntoView();
}

main();
