"""Cost of ``pac_conv2d`` against ``F.conv2d`` of the same shape and the unfold reference.

Per shape ``B,Cin,Cout,H,W`` (3x3 kernel, stride 1, padding 1, the Gaussian kernel without
normalisation, as in GAC3D's heads; one-channel guidance, as a depth map):

* time: forward (under ``torch.no_grad``) and forward + backward (gradients of input,
  guidance, weight and bias); medians of ``--repeats`` runs after ``--warmup`` runs, the
  three implementations interleaved within every repeat (these machines are noisy);
* peak memory of forward (with autograd recording) and of forward + backward: the peak of
  the bytes allocated during the call above what was live before it. On CUDA
  ``torch.cuda.max_memory_allocated``; on the CPU the running total of the CPU allocator's
  allocations and frees reported to ``torch.profiler`` (``profile_memory=True``), i.e. every
  tensor allocation, kernel-internal workspaces included (oneDNN's own scratchpad of
  ``F.conv2d`` is not a torch allocation and is not counted). Also the bytes autograd saves
  for backward (``saved_tensors_hooks``).

Unfold reference: ``F.unfold`` to ``(B, Cin * k^2, H * W)``, the kernel from the unfolded
guidance, an einsum; the form of the public reference implementation, whose ``k^2``-sized
activations the reference notes report as the cause of out-of-memory errors.

Targets: forward <= 2.0x and forward + backward <= 2.5x the plain convolution's time, peak
memory <= 0.5x the unfold reference's.

    python benchmarks/pac_conv.py --device cpu [--repeats 10] \\
        [--shapes 2,64,256,96,320 2,128,256,192,640] [--out benchmarks/results/pac_conv_cpu.md]
"""
import argparse
import os
import os.path as osp
import statistics
import time

import torch
import torch.nn.functional as F

from mono3d_plugins.ops import pac_conv2d

DEFAULT_SHAPES = ('2,64,256,96,320', '2,128,256,192,640')  # GAC3D head; a larger one
KERNEL = 3
PADDING = 1
MIB = 2 ** 20


def unfold_pac(x, g, w, b):
    """The unfold reference (Gaussian kernel, no normalisation, padding 1, stride 1)."""
    bsz, cin, h, wd = x.shape
    k2 = KERNEL * KERNEL
    xu = F.unfold(x, KERNEL, padding=PADDING).view(bsz, cin, k2, h * wd)
    gu = F.unfold(g, KERNEL, padding=PADDING).view(bsz, g.shape[1], k2, h * wd)
    kern = torch.exp(-0.5 * (gu - gu[:, :, k2 // 2:k2 // 2 + 1]).square().sum(1))
    out = torch.einsum('bckl,bkl,ock->bol', xu, kern, w.reshape(w.shape[0], cin, k2))
    return (out + b.view(1, -1, 1)).view(bsz, -1, h, wd)


IMPLS = {
    'conv2d': lambda x, g, w, b: F.conv2d(x, w, b, padding=PADDING),
    'pac_conv2d': lambda x, g, w, b: pac_conv2d(x, g, w, b, padding=PADDING),
    'unfold_ref': unfold_pac,
}


def make_inputs(shape, device):
    bsz, cin, cout, h, w = shape
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(bsz, cin, h, w, generator=gen)
    g = torch.rand(bsz, 1, h, w, generator=gen) * 3  # a smooth-ish depth-like guidance
    weight = torch.randn(cout, cin, KERNEL, KERNEL, generator=gen) * (cin * KERNEL ** 2) ** -0.5
    bias = torch.randn(cout, generator=gen)
    grad = torch.randn(bsz, cout, h, w, generator=gen)
    tensors = [t.to(device) for t in (x, g, weight, bias, grad)]
    for t in tensors[:4]:
        t.requires_grad_(True)
    return tensors


def _sync(device):
    if device.type == 'cuda':
        torch.cuda.synchronize(device)


def time_forward(fn, inputs, device):
    with torch.no_grad():
        _sync(device)
        t0 = time.perf_counter()
        fn(*inputs[:4])
        _sync(device)
        return time.perf_counter() - t0


def time_forward_backward(fn, inputs, device):
    for t in inputs[:4]:
        t.grad = None
    _sync(device)
    t0 = time.perf_counter()
    fn(*inputs[:4]).backward(inputs[4])
    _sync(device)
    return time.perf_counter() - t0


def _cpu_peak(call):
    """Peak bytes allocated above the start while ``call()`` runs (CPU, via the profiler)."""
    from torch._C._profiler import _EventType
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
        call()
    nodes, sizes = list(prof.profiler.kineto_results.experimental_event_tree()), []
    while nodes:
        node = nodes.pop()
        nodes.extend(node.children)
        if node.tag == _EventType.Allocation and node.extra_fields.device.type == 'cpu':
            sizes.append((node.start_time_ns, node.extra_fields.alloc_size))
    total = peak = 0
    for _, size in sorted(sizes):
        total += size
        peak = max(peak, total)
    return peak


def peak_bytes(call, device):
    if device.type != 'cuda':
        return _cpu_peak(call)
    _sync(device)
    torch.cuda.reset_peak_memory_stats(device)
    start = torch.cuda.memory_allocated(device)
    call()
    _sync(device)
    return torch.cuda.max_memory_allocated(device) - start


def measure_memory(fn, inputs, device):
    """(peak of forward with autograd recording, peak of forward + backward, saved bytes)."""
    for t in inputs[:4]:
        t.grad = None
    peak_fwd = peak_bytes(lambda: fn(*inputs[:4]), device)
    for t in inputs[:4]:
        t.grad = None
    peak_fb = peak_bytes(lambda: fn(*inputs[:4]).backward(inputs[4]), device)
    for t in inputs[:4]:
        t.grad = None
    saved = {}

    def pack(t):  # count each storage once (views of one tensor share it)
        saved[t.untyped_storage().data_ptr()] = t.untyped_storage().nbytes()
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        out = fn(*inputs[:4])
    del out
    return peak_fwd, peak_fb, sum(saved.values())


def run_shape(shape, device, repeats, warmup):
    inputs = make_inputs(shape, device)
    with torch.no_grad():
        ref = unfold_pac(*inputs[:4])
        err = (pac_conv2d(*inputs[:4], padding=PADDING) - ref).abs().max().item()
        del ref
    times = {name: ([], []) for name in IMPLS}
    for i in range(warmup + repeats):
        for name, fn in IMPLS.items():
            t_f = time_forward(fn, inputs, device)
            t_fb = time_forward_backward(fn, inputs, device)
            if i >= warmup:
                times[name][0].append(t_f)
                times[name][1].append(t_fb)
    rows = {}
    for name, fn in IMPLS.items():
        fwd, fb = (statistics.median(v) for v in times[name])
        rows[name] = (fwd, fb, *measure_memory(fn, inputs, device))
    return rows, err


def format_table(results, args, device):
    lines = [f'# pac_conv2d benchmark ({device.type})', '',
             f'torch {torch.__version__}, {torch.get_num_threads()} threads, device '
             f'{torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"}, '
             f'float32, 3x3, stride 1, padding 1, Gaussian kernel, no normalisation, '
             f'1-channel guidance; median of {args.repeats} (after {args.warmup} warm-up), '
             'implementations interleaved.', '',
             '| shape B,Cin,Cout,H,W | impl | fwd ms | fwd+bwd ms | fwd / conv | '
             'fwd+bwd / conv | peak fwd MiB | peak fwd+bwd MiB | saved MiB | '
             'peak fwd+bwd / unfold |',
             '|---|---|---:|---:|---:|---:|---:|---:|---:|---:|']
    verdicts = []
    for shape, (rows, err) in results.items():
        conv, unf = rows['conv2d'], rows['unfold_ref']
        for name, (fwd, fb, pk_f, pk_fb, saved) in rows.items():
            lines.append(f'| {shape} | {name} | {fwd * 1e3:.0f} | {fb * 1e3:.0f} | '
                         f'{fwd / conv[0]:.2f} | {fb / conv[1]:.2f} | {pk_f / MIB:.0f} | '
                         f'{pk_fb / MIB:.0f} | {saved / MIB:.0f} | {pk_fb / unf[3]:.2f} |')
        fwd, fb, pk_f, pk_fb, _ = rows['pac_conv2d']
        checks = [('fwd <= 2.0x conv', fwd / conv[0], 2.0),
                  ('fwd+bwd <= 2.5x conv', fb / conv[1], 2.5),
                  ('peak fwd <= 0.5x unfold', pk_f / unf[2], 0.5),
                  ('peak fwd+bwd <= 0.5x unfold', pk_fb / unf[3], 0.5)]
        verdicts.append(f'- {shape}: max |pac - unfold| = {err:.1e}; ' + '; '.join(
            f'{what}: {ratio:.2f} {"met" if ratio <= limit else "NOT met"}'
            for what, ratio, limit in checks))
    return '\n'.join(lines + ['', 'Targets (pac_conv2d):'] + verdicts) + '\n'


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--device', default='cpu', choices=('cpu', 'cuda'))
    parser.add_argument('--repeats', type=int, default=10)
    parser.add_argument('--warmup', type=int, default=2)
    parser.add_argument('--shapes', nargs='+', default=list(DEFAULT_SHAPES),
                        help='B,Cin,Cout,H,W per shape')
    parser.add_argument('--out', default=None,
                        help='Markdown file (default benchmarks/results/pac_conv_<device>.md)')
    args = parser.parse_args()
    if args.device == 'cuda' and not torch.cuda.is_available():
        parser.error('--device cuda: CUDA is not available')
    device = torch.device(args.device)
    results = {}
    for spec in args.shapes:
        shape = tuple(int(v) for v in spec.split(','))
        if len(shape) != 5:
            parser.error(f'--shapes: expected B,Cin,Cout,H,W, got {spec!r}')
        results[spec] = run_shape(shape, device, args.repeats, args.warmup)
        print(f'{spec}: done', flush=True)
    table = format_table(results, args, device)
    print(table)
    out = args.out or osp.join(osp.dirname(osp.abspath(__file__)), 'results',
                               f'pac_conv_{args.device}.md')
    os.makedirs(osp.dirname(osp.abspath(out)), exist_ok=True)
    with open(out, 'w') as f:
        f.write(table)
    print(f'written to {out}')


if __name__ == '__main__':
    main()
