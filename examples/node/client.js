// A second-language client of the viewplan gRPC service (docs: examples/node/README.md).
// Usage: node client.js --address HOST:PORT [--token T] [--method M] [--cameras sphere:N] [--width W]
//        [--height H] [--rcc R] MESH_FILE
// Uploads the mesh in 1 MiB chunks, creates a job, prints its watch events to stderr and the plan as
// one JSON line on stdout. Unset options send nothing, so the server's documented defaults apply.
'use strict';
const crypto = require('crypto');
const fs = require('fs');
const path = require('path');
const grpc = require('@grpc/grpc-js');
const protoLoader = require('@grpc/proto-loader');

const PROTO = path.join(__dirname, '..', '..', 'proto', 'viewplan', 'v1', 'viewplan.proto');
const CHUNK = 1 << 20;

function parseArgs(argv) {
  const opts = {address: '127.0.0.1:50051'};
  const rest = [];
  for (let i = 0; i < argv.length; i++) {
    if (argv[i].startsWith('--')) opts[argv[i].slice(2)] = argv[++i];
    else rest.push(argv[i]);
  }
  if (rest.length !== 1) throw new Error('give exactly one mesh file');
  opts.mesh = rest[0];
  return opts;
}

function loadService() {
  const def = protoLoader.loadSync(PROTO, {keepCase: true, longs: Number, enums: String, defaults: false,
                                           oneofs: true});
  return grpc.loadPackageDefinition(def).viewplan.v1.ViewPlanner;
}

function upload(stub, meta, file) {
  const data = fs.readFileSync(file);
  const sha256 = crypto.createHash('sha256').update(data).digest('hex');
  return new Promise((resolve, reject) => {
    const call = stub.UploadMesh(meta, (err, reply) => (err ? reject(err) : resolve(reply)));
    call.write({header: {filename: path.basename(file), total_size: data.length, sha256}});
    for (let off = 0; off < data.length; off += CHUNK) call.write({chunk: data.subarray(off, off + CHUNK)});
    call.end();
  });
}

function unary(stub, name, request, meta) {
  return new Promise((resolve, reject) => stub[name](request, meta, (err, reply) => (err ? reject(err) : resolve(reply))));
}

function watch(stub, jobId, meta) {
  return new Promise((resolve, reject) => {
    let last = null;
    const call = stub.WatchJob({job_id: jobId}, meta);
    call.on('data', (event) => {
      last = event.job;
      const p = last.progress || {};
      process.stderr.write(`${last.state} ${p.stage} ${((p.fraction || 0) * 100).toFixed(0)}%\n`);
    });
    call.on('error', reject);
    call.on('end', () => resolve(last));
  });
}

function result(stub, jobId, meta) {
  return new Promise((resolve, reject) => {
    let plan = null;
    const call = stub.GetResult({job_id: jobId, include_visibility: false}, meta);
    call.on('data', (chunk) => { if (chunk.result) plan = chunk.result; });
    call.on('error', reject);
    call.on('end', () => resolve(plan));
  });
}

async function main() {
  const opts = parseArgs(process.argv.slice(2));
  const Service = loadService();
  const stub = new Service(opts.address, grpc.credentials.createInsecure());
  const meta = new grpc.Metadata();
  if (opts.token) meta.add('authorization', `Bearer ${opts.token}`);
  const uploaded = await upload(stub, meta, opts.mesh);
  const spec = {mesh_id: uploaded.mesh_id};
  if (opts.method) spec.method = opts.method;
  if (opts.cameras) spec.cameras = {generator: opts.cameras};
  if (opts.width || opts.height) {
    spec.intrinsics = {};
    if (opts.width) spec.intrinsics.width = Number(opts.width);
    if (opts.height) spec.intrinsics.height = Number(opts.height);
  }
  if (opts.rcc) spec.rcc = Number(opts.rcc);
  const job = await unary(stub, 'CreateJob', {spec}, meta);
  const final = await watch(stub, job.job_id, meta);
  if (!final || final.state !== 'JOB_STATE_SUCCEEDED') {
    throw new Error(`job ${job.job_id} ended ${final && final.state}: ${final && final.error}`);
  }
  const plan = await result(stub, job.job_id, meta);
  process.stdout.write(JSON.stringify({job_id: job.job_id, mesh_id: uploaded.mesh_id, views: plan.views,
                                       n_views: plan.n_views, coverage: plan.coverage, method: plan.method}) + '\n');
  stub.close();
}

main().catch((err) => {
  process.stderr.write(`viewplan node client: ${err.code !== undefined ? grpc.status[err.code] + ': ' : ''}` +
                       `${err.details || err.message}\n`);
  process.exit(1);
});
