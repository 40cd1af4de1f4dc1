#!/usr/bin/env python3
"""Raw-odometry baseline: a CARMEN *.odom.txt pose stream linearly interpolated (theta on the circle)
at the *.scans.txt stamps, written as TUM, for eval-relations. Usage: odom.txt scans.txt out.tum"""
import sys, math, bisect
odom=[l.split() for l in open(sys.argv[1]) if not l.startswith('#')]
t=[float(o[0]) for o in odom]; x=[float(o[1]) for o in odom]; y=[float(o[2]) for o in odom]; th=[float(o[3]) for o in odom]
out=open(sys.argv[3],'w'); out.write('# t x y z qx qy qz qw\n')
for l in open(sys.argv[2]):
    if l.startswith('#'): continue
    s=l.split()[0]; ts=float(s)
    i=bisect.bisect_right(t,ts)
    if i<=0: j=k=0; a=0.0
    elif i>=len(t): j=k=len(t)-1; a=0.0
    else:
        j,k=i-1,i; a=(ts-t[j])/(t[k]-t[j]) if t[k]>t[j] else 0.0
    px=x[j]+a*(x[k]-x[j]); py=y[j]+a*(y[k]-y[j])
    d=math.atan2(math.sin(th[k]-th[j]),math.cos(th[k]-th[j])); pt=th[j]+a*d
    out.write(f"{s} {px:.9f} {py:.9f} 0 0 0 {math.sin(pt/2):.12f} {math.cos(pt/2):.12f}\n")
