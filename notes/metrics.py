import ast, sys, os, re
root=sys.argv[1]
longest=[]; crossing=set()
for d,_,fs in os.walk(os.path.join(root,"zdpin")):
    for f in fs:
        if not f.endswith(".py"): continue
        p=os.path.join(d,f); src=open(p).read(); tree=ast.parse(src)
        mod=os.path.relpath(p,root)[:-3].replace("/",".")
        for n in ast.walk(tree):
            if isinstance(n,(ast.FunctionDef,ast.AsyncFunctionDef)):
                longest.append((n.end_lineno-n.lineno+1, mod+"."+n.name))
            if isinstance(n,ast.ImportFrom) and n.module and n.module.startswith("zdpin"):
                for a in n.names:
                    if a.name.startswith("_") and not a.name.startswith("__") and n.module != mod:
                        crossing.add((mod, n.module, a.name))
longest.sort(reverse=True)
print("longest:", longest[:5])
mods=sorted({c[0] for c in crossing})
print("modules importing another module's _names:", len(mods))
for m in mods: print("  ", m, sorted({c[2] for c in crossing if c[0]==m}))
