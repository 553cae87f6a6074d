"""A small YOLO-style detector: conv-BN-ReLU backbone to stride 32, a two-level FPN, YOLOv5
heads at strides 8 and 16 with 3 anchors each, decode baked in.

forward(x) in training mode returns the raw head maps [B, na, H, W, 5+nc] per level; with
decode=True (eval / export) it returns [B, N, 5+nc]: cx, cy, w, h in input px, objectness,
per-class scores (all sigmoid), the YOLOv5 output layout the Rust decoder expects.
"""
import torch
import torch.nn as nn
import torch.nn.functional as F


class ConvBNAct(nn.Sequential):
    def __init__(self, c_in, c_out, k=3, s=1):
        super().__init__(nn.Conv2d(c_in, c_out, k, s, k // 2, bias=False),
                         nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))


class Res(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.a = ConvBNAct(c, c // 2, 1)
        self.b = ConvBNAct(c // 2, c, 3)

    def forward(self, x):
        return x + self.b(self.a(x))


class Detector(nn.Module):
    def __init__(self, nc=2, width=16, anchors=None, input_hw=(256, 320), channels=None):
        super().__init__()
        w = width
        # channels per stride 2, 4, 8, 16, 32 (default: width x 1, 2, 4, 8, 16)
        c = list(channels) if channels else [w, 2 * w, 4 * w, 8 * w, 16 * w]
        self.channels = c
        self.nc, self.na, self.no = nc, 3, 5 + nc
        self.strides = (8, 16)
        self.input_hw = tuple(input_hw)
        self.width = width
        self.stem = nn.Sequential(ConvBNAct(3, c[0], 3, 2), ConvBNAct(c[0], c[1], 3, 2), Res(c[1]))  # /4
        self.s8 = nn.Sequential(ConvBNAct(c[1], c[2], 3, 2), Res(c[2]), Res(c[2]))                 # /8
        self.s16 = nn.Sequential(ConvBNAct(c[2], c[3], 3, 2), Res(c[3]), Res(c[3]))                # /16
        self.s32 = nn.Sequential(ConvBNAct(c[3], c[4], 3, 2), Res(c[4]), Res(c[4]))                # /32
        self.lat32 = ConvBNAct(c[4], c[3], 1)
        self.fuse16 = nn.Sequential(ConvBNAct(2 * c[3], c[3], 1), ConvBNAct(c[3], c[3], 3))
        self.lat16 = ConvBNAct(c[3], c[2], 1)
        self.fuse8 = nn.Sequential(ConvBNAct(2 * c[2], c[2], 1), ConvBNAct(c[2], c[2], 3))
        self.head8 = nn.Conv2d(c[2], self.na * self.no, 1)
        self.head16 = nn.Conv2d(c[3], self.na * self.no, 1)
        if anchors is None:  # (w, h) in input px, 3 per level, small level first
            anchors = [[6, 2], [12, 4], [16, 10], [28, 16], [48, 28], [90, 54]]
        self.register_buffer("anchors", torch.tensor(anchors, dtype=torch.float32).view(2, 3, 2))
        self._init_bias()

    def _init_bias(self):
        import math
        for head, s in ((self.head8, 8), (self.head16, 16)):
            b = head.bias.view(self.na, self.no)
            with torch.no_grad():
                b[:, 4] += math.log(8 / (640 / s) ** 2)  # few objects per image
                b[:, 5:] += math.log(0.6 / (self.nc - 0.99))

    def features(self, x):
        x4 = self.stem(x)
        x8 = self.s8(x4)
        x16 = self.s16(x8)
        x32 = self.s32(x16)
        p16 = self.fuse16(torch.cat([F.interpolate(self.lat32(x32), scale_factor=2.0, mode="nearest"), x16], 1))
        p8 = self.fuse8(torch.cat([F.interpolate(self.lat16(p16), scale_factor=2.0, mode="nearest"), x8], 1))
        return [self.head8(p8), self.head16(p16)]

    def forward(self, x, decode=False):
        outs = []
        for y in self.features(x):
            b, _, h, w = y.shape
            outs.append(y.view(b, self.na, self.no, h, w).permute(0, 1, 3, 4, 2))
        if not decode:
            return outs
        return self.decode(outs)

    def decode(self, outs):
        res = []
        for i, y in enumerate(outs):
            b, na, h, w, no = y.shape
            s = self.strides[i]
            gy, gx = torch.meshgrid(torch.arange(h, dtype=torch.float32, device=y.device),
                                    torch.arange(w, dtype=torch.float32, device=y.device), indexing="ij")
            grid = torch.stack([gx, gy], -1).view(1, 1, h, w, 2)
            anchor = self.anchors[i].view(1, na, 1, 1, 2)
            p = y.sigmoid()
            xy = (p[..., 0:2] * 2 - 0.5 + grid) * s
            wh = (p[..., 2:4] * 2) ** 2 * anchor
            res.append(torch.cat([xy, wh, p[..., 4:]], -1).reshape(b, -1, no))
        return torch.cat(res, 1)


def count_params(m):
    return sum(p.numel() for p in m.parameters())
