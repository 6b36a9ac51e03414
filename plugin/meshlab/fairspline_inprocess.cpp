/****************************************************************************
* fairspline: MeshLab bridge plugin. GPL-3.0-or-later.                       *
* The in-process runner (see fairspline_bridge.h). When the host process     *
* already runs Python (pymeshlab), the engine is called in that interpreter: *
* fairspline.doors.bridge.run_in_memory, through the Python C API, with the  *
* GIL. The C API is found at run time in the running process (dlsym), never  *
* linked, so the same plugin loads into MeshLab, where no Python runs and    *
* the subprocess runner is used. The layer goes over as arrays (the values   *
* VCG's PLY exporter would write) and the result layers come back as arrays  *
* (the values the engine's PLY would hold), so the mesh is the same, bit for *
* bit, as through the subprocess and the CLI.                                *
****************************************************************************/
#include "fairspline_bridge.h"

#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonValue>

#include <dlfcn.h>

#include <cstdint>
#include <cstring>
#include <sys/types.h>

namespace fairspline {

namespace {

// The few C API functions used, as the stable ABI declares them; PyObject is opaque here.
struct PyObj;
typedef ssize_t PySize;

struct PythonApi
{
	int (*IsInitialized)() = nullptr;
	int (*GILStateEnsure)() = nullptr;
	void (*GILStateRelease)(int) = nullptr;
	PyObj *(*ImportModule)(const char *) = nullptr;
	PyObj *(*GetAttrString)(PyObj *, const char *) = nullptr;
	PyObj *(*CallObject)(PyObj *, PyObj *) = nullptr;
	PyObj *(*TupleNew)(PySize) = nullptr;
	int (*TupleSetItem)(PyObj *, PySize, PyObj *) = nullptr;  // steals the item
	PyObj *(*TupleGetItem)(PyObj *, PySize) = nullptr;        // borrowed
	PySize (*TupleSize)(PyObj *) = nullptr;
	PySize (*ListSize)(PyObj *) = nullptr;
	PyObj *(*ListGetItem)(PyObj *, PySize) = nullptr;  // borrowed
	PyObj *(*BytesFromStringAndSize)(const char *, PySize) = nullptr;
	int (*BytesAsStringAndSize)(PyObj *, char **, PySize *) = nullptr;
	PyObj *(*UnicodeFromString)(const char *) = nullptr;
	const char *(*UnicodeAsUTF8)(PyObj *) = nullptr;
	PyObj *(*LongFromVoidPtr)(void *) = nullptr;
	PyObj *(*ObjectStr)(PyObj *) = nullptr;
	void (*ErrFetch)(PyObj **, PyObj **, PyObj **) = nullptr;
	void (*DecRef)(PyObj *) = nullptr;
	bool complete = false;
};

template <class F>
bool resolve(F &fn, const char *name)
{
	fn = reinterpret_cast<F>(dlsym(RTLD_DEFAULT, name));
	return fn != nullptr;
}

/** The C API of the Python running in this process, or nullptr (no Python, or not initialised). */
const PythonApi *runningPython()
{
	static const PythonApi api = [] {
		PythonApi a;
		a.complete = resolve(a.IsInitialized, "Py_IsInitialized") && resolve(a.GILStateEnsure, "PyGILState_Ensure") &&
		             resolve(a.GILStateRelease, "PyGILState_Release") &&
		             resolve(a.ImportModule, "PyImport_ImportModule") &&
		             resolve(a.GetAttrString, "PyObject_GetAttrString") &&
		             resolve(a.CallObject, "PyObject_CallObject") && resolve(a.TupleNew, "PyTuple_New") &&
		             resolve(a.TupleSetItem, "PyTuple_SetItem") && resolve(a.TupleGetItem, "PyTuple_GetItem") &&
		             resolve(a.TupleSize, "PyTuple_Size") && resolve(a.ListSize, "PyList_Size") &&
		             resolve(a.ListGetItem, "PyList_GetItem") &&
		             resolve(a.BytesFromStringAndSize, "PyBytes_FromStringAndSize") &&
		             resolve(a.BytesAsStringAndSize, "PyBytes_AsStringAndSize") &&
		             resolve(a.UnicodeFromString, "PyUnicode_FromString") &&
		             resolve(a.UnicodeAsUTF8, "PyUnicode_AsUTF8") && resolve(a.LongFromVoidPtr, "PyLong_FromVoidPtr") &&
		             resolve(a.ObjectStr, "PyObject_Str") && resolve(a.ErrFetch, "PyErr_Fetch") &&
		             resolve(a.DecRef, "Py_DecRef");
		return a;
	}();
	return api.complete && api.IsInitialized() ? &api : nullptr;
}

/** Holds the GIL (taken in the constructor) and the references made under it. */
class Gil
{
public:
	explicit Gil(const PythonApi &api) : py(api), state(api.GILStateEnsure()) {}
	~Gil()
	{
		for (auto it = owned.rbegin(); it != owned.rend(); ++it)
			py.DecRef(*it);
		py.GILStateRelease(state);
	}
	/** Keeps a new reference until the end (nullptr passes through). */
	PyObj *own(PyObj *o)
	{
		if (o)
			owned.push_back(o);
		return o;
	}
	/** The pending Python error as one line (and clears it). */
	QString error()
	{
		PyObj *type = nullptr, *value = nullptr, *tb = nullptr;
		py.ErrFetch(&type, &value, &tb);
		own(type), own(value), own(tb);
		PyObj *text = own(value ? py.ObjectStr(value) : nullptr);
		const char *utf8 = text ? py.UnicodeAsUTF8(text) : nullptr;
		QString line = utf8 ? QString::fromUtf8(utf8) : QString("unknown Python error");
		if (!utf8)
			py.ErrFetch(&type, &value, &tb), own(type), own(value), own(tb);
		return line.replace('\n', ' ').trimmed();
	}
	PyObj *bytes(const void *data, size_t size)
	{
		return py.BytesFromStringAndSize(static_cast<const char *>(data), PySize(size));
	}
	/** The bytes of `o`, or false when it is not a bytes object. */
	bool data(PyObj *o, const char *&ptr, PySize &size)
	{
		char *p = nullptr;
		if (!o || py.BytesAsStringAndSize(o, &p, &size) != 0)
			return false;
		ptr = p;
		return true;
	}

	const PythonApi &py;

private:
	int state;
	std::vector<PyObj *> owned;
};

/** The host's progress callback, called by the engine (ctypes) with the GIL released. */
struct Progress
{
	vcg::CallBackPos *cb = nullptr;
	QString lastText;
};

int progressCallback(void *context, double percent, const char *text)
{
	Progress *p = static_cast<Progress *>(context);
	const QString said = QString::fromUtf8(text ? text : "").trimmed();
	// "done" is the plugin's to say, once, after the layers are in the document (as for the subprocess)
	if (!p->cb || said.isEmpty() || said == "done" || said == p->lastText)
		return 1;
	p->lastText = said;
	const int pct = qBound(5, int(5 + 0.9 * percent), 95);
	return p->cb(pct, qUtf8Printable("fairspline: " + said + fscompat::CB_END)) ? 1 : 0;
}

template <class T>
bool takeArray(Gil &gil, PyObj *o, size_t count, std::vector<T> &out)
{
	const char *ptr = nullptr;
	PySize size = 0;
	if (!gil.data(o, ptr, size) || size_t(size) != count * sizeof(T))
		return false;
	out.resize(count);
	if (count)
		std::memcpy(out.data(), ptr, count * sizeof(T));
	return true;
}

/** One result layer from its buffers (bridge.layer_buffers) into a new mesh, as VCG's PLY importer
 *  builds it from the engine's PLY: coordinates, RGBA, quality, faces, edges, float attributes. */
QString buildLayer(Gil &gil, PyObj *buffers, const QJsonObject &info, BridgeResult::Layer &layer)
{
	typedef CMeshO::VertexType::QualityType VQ;
	const PySize n = gil.py.TupleSize(buffers);
	if (n != 7)
		return "its buffers are not 7";
	const size_t nv = size_t(info.value("vertices").toDouble()), nf = size_t(info.value("faces").toDouble()),
	             ne = size_t(info.value("edges").toDouble());
	std::vector<double> v;
	std::vector<int32_t> f, e;
	std::vector<uint8_t> col;
	std::vector<float> q, attrs;
	if (!takeArray(gil, gil.py.TupleGetItem(buffers, 0), 3 * nv, v) ||
	    !takeArray(gil, gil.py.TupleGetItem(buffers, 1), 3 * nf, f) ||
	    !takeArray(gil, gil.py.TupleGetItem(buffers, 2), 2 * ne, e) ||
	    !takeArray(gil, gil.py.TupleGetItem(buffers, 3), 4 * nv, col) ||
	    !takeArray(gil, gil.py.TupleGetItem(buffers, 4), nv, q))
		return "its buffers do not match its vertex, face and edge counts";
	const char *names = gil.py.UnicodeAsUTF8(gil.py.TupleGetItem(buffers, 5));
	if (!names)
		return "its attribute names are not text";
	for (const QString &a : QString::fromUtf8(names).split('\n', Qt::SkipEmptyParts))
		layer.attributes.push_back(a.toStdString());
	if (!takeArray(gil, gil.py.TupleGetItem(buffers, 6), nv * layer.attributes.size(), attrs))
		return "its attributes do not match its vertex count";
	for (int32_t i : f)
		if (i < 0 || size_t(i) >= nv)
			return "a face refers to a vertex it does not have";
	for (int32_t i : e)
		if (i < 0 || size_t(i) >= nv)
			return "an edge refers to a vertex it does not have";

	layer.mesh.reset(new CMeshO);
	CMeshO &cm = *layer.mesh;
	vcg::tri::Allocator<CMeshO>::AddVertices(cm, nv);
	for (size_t i = 0; i < nv; ++i) {
		CVertexO &vx = cm.vert[i];
		vx.P() = CMeshO::CoordType(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
		vx.C() = vcg::Color4b(col[4 * i], col[4 * i + 1], col[4 * i + 2], col[4 * i + 3]);
		vx.Q() = VQ(q[i]);
	}
	if (nf) {
		vcg::tri::Allocator<CMeshO>::AddFaces(cm, nf);
		for (size_t i = 0; i < nf; ++i)
			for (int k = 0; k < 3; ++k)
				cm.face[i].V(k) = &cm.vert[f[3 * i + k]];
	}
	if (ne) {
		vcg::tri::Allocator<CMeshO>::AddEdges(cm, ne);
		for (size_t i = 0; i < ne; ++i)
			for (int k = 0; k < 2; ++k)
				cm.edge[i].V(k) = &cm.vert[e[2 * i + k]];
	}
	// the PLY route gives attributes only where the importer reads them (not MeshLab 2020.09)
	if (!fscompat::PLY_READS_ATTRIBUTES)
		layer.attributes.clear();
	for (size_t a = 0; a < layer.attributes.size(); ++a) {
		auto h = vcg::tri::Allocator<CMeshO>::AddPerVertexAttribute<float>(cm, layer.attributes[a]);
		for (size_t i = 0; i < nv; ++i)
			h[i] = attrs[a * nv + i];
	}
	// what VCG's PLY importer reports for the engine's PLY: colour, quality, and edges if any
	layer.mask = vcg::tri::io::Mask::IOM_VERTCOLOR | vcg::tri::io::Mask::IOM_VERTQUALITY;
	if (ne)
		layer.mask |= vcg::tri::io::Mask::IOM_EDGEINDEX;
	return QString();
}

}  // namespace

bool runInProcess(const char *filterName, const QJsonObject &params, const MeshModel &m, vcg::CallBackPos *cb,
                  BridgeResult &r)
{
	const QByteArray want = qgetenv("FAIRSPLINE_ENGINE").trimmed().toLower();
	if (want == "subprocess")
		return false;
	const PythonApi *api = runningPython();
	if (!api)
		return false;

	// 1. the layer as VCG's PLY exporter numbers it: the live vertices in order, faces and edges over
	//    them, the camera as its 23 values (in the exporter's precision) when the shot is valid
	const CMeshO &cm = m.cm;
	std::vector<double> v;
	std::vector<int32_t> f, e;
	std::vector<int> index(cm.vert.size(), -1);
	v.reserve(3 * size_t(cm.vn));
	int next = 0;
	for (size_t i = 0; i < cm.vert.size(); ++i) {
		if (cm.vert[i].IsD())
			continue;
		index[i] = next++;
		for (int k = 0; k < 3; ++k)
			v.push_back(double(cm.vert[i].cP()[k]));
	}
	for (const CFaceO &face : cm.face) {
		if (face.IsD())
			continue;
		for (int k = 0; k < 3; ++k)
			f.push_back(index[vcg::tri::Index(cm, face.cV(k))]);
	}
	for (const CEdgeO &edge : cm.edge) {
		if (edge.IsD())
			continue;
		for (int k = 0; k < 2; ++k)
			e.push_back(index[vcg::tri::Index(cm, edge.cV(k))]);
	}
	std::vector<double> camera;
	if (cm.shot.IsValid()) {
		typedef vcg::Shot<CMeshO::ScalarType>::ScalarType S;  // the exporter's ShotScalarType
		const auto &x = cm.shot.Extrinsics;
		const auto &in = cm.shot.Intrinsics;
		for (int k = 0; k < 3; ++k)
			camera.push_back(double(S(x.Tra()[k])));
		for (int a = 0; a < 3; ++a)
			for (int b = 0; b < 3; ++b)
				camera.push_back(double(S(x.Rot()[a][b])));
		camera.push_back(double(S(in.FocalMm)));
		camera.push_back(double(S(in.PixelSizeMm[0])));
		camera.push_back(double(S(in.PixelSizeMm[1])));
		camera.push_back(double(S(in.CenterPx[0])));
		camera.push_back(double(S(in.CenterPx[1])));
		camera.push_back(double(in.ViewportPx[0]));
		camera.push_back(double(in.ViewportPx[1]));
		for (int k = 0; k < 4; ++k)
			camera.push_back(double(S(in.k[k])));
	}
	const QByteArray paramsJson = QJsonDocument(params).toJson(QJsonDocument::Compact);

	// 2. the engine, in this interpreter
	// (false: this interpreter cannot import the engine, and the subprocess runs it, without the GIL)
	return [&]() -> bool {
		Gil gil(*api);
		const PythonApi &py = *api;
		PyObj *module = gil.own(py.ImportModule("fairspline.doors.bridge"));
		PyObj *run = module ? gil.own(py.GetAttrString(module, "run_in_memory")) : nullptr;
		if (!run) {
			r.log << "fairspline: this Python cannot run the engine in-process (" + gil.error() +
			             "); running it as a subprocess";
			return false;
		}
		Progress progress;
		progress.cb = cb;
		int (*callback)(void *, double, const char *) = progressCallback;
		PyObj *args = gil.own(py.TupleNew(8));
		PyObj *items[8] = {
			py.UnicodeFromString(filterName),
			py.UnicodeFromString(paramsJson.constData()),
			gil.bytes(v.data(), v.size() * sizeof(double)),
			gil.bytes(f.data(), f.size() * sizeof(int32_t)),
			gil.bytes(e.data(), e.size() * sizeof(int32_t)),
			gil.bytes(camera.data(), camera.size() * sizeof(double)),
			py.LongFromVoidPtr(reinterpret_cast<void *>(callback)),
			py.LongFromVoidPtr(&progress),
		};
		bool built = args != nullptr;
		for (int k = 0; k < 8; ++k) {
			if (args && items[k])
				py.TupleSetItem(args, k, items[k]);  // stolen by the tuple
			else {
				built = false;
				if (items[k])
					py.DecRef(items[k]);
			}
		}
		r.engine = "in-process";
		if (!built) {
			r.fail(Failure::Internal, "cannot hand the layer to the Python engine: " + gil.error());
			return true;
		}
		std::vector<double>().swap(v);  // the engine has its own copy
		PyObj *result = gil.own(py.CallObject(run, args));
		if (!result) {
			r.fail(Failure::Internal, "the Python engine failed: " + gil.error());
			return true;
		}

		// 3. its report and layers; anything unexpected is an error, nothing is added yet
		const char *reportText = py.TupleSize(result) == 2 ? py.UnicodeAsUTF8(py.TupleGetItem(result, 0)) : nullptr;
		QJsonParseError perr;
		const QJsonDocument doc = QJsonDocument::fromJson(QByteArray(reportText ? reportText : ""), &perr);
		if (!reportText || perr.error != QJsonParseError::NoError || !doc.isObject()) {
			r.fail(Failure::Internal, "the Python engine's report is not valid" +
			                              (reportText ? ": " + perr.errorString() : QString()));
			return true;
		}
		const QJsonObject report = doc.object();
		if (!report.value("ok").toBool()) {
			const QString kind = report.value("kind").toString();
			const QString error = report.value("error").toString("the Python engine failed");
			if (kind == "cancelled")
				r.fail(Failure::Cancelled, "cancelled; the document is unchanged");
			else
				r.fail(kind == "bad_input" ? Failure::BadInput : Failure::Internal, error);
			return true;
		}
		for (const QJsonValue &n : report.value("notices").toArray())
			r.log << "fairspline: notice: " + n.toString();
		const QJsonArray infos = report.value("layers").toArray();
		PyObj *buffers = py.TupleGetItem(result, 1);
		if (infos.isEmpty() || py.ListSize(buffers) != infos.size()) {
			r.fail(Failure::Internal, "the Python engine returned no layer, or not one per layer of its report");
			return true;
		}
		for (int k = 0; k < infos.size(); ++k) {
			const QJsonObject info = infos[k].toObject();
			BridgeResult::Layer layer;
			layer.name = info.value("name").toString(QString("layer %1").arg(k));
			const QString why = buildLayer(gil, py.ListGetItem(buffers, k), info, layer);
			if (!why.isEmpty()) {
				r.fail(Failure::Internal, QString("the Python engine's layer '%1': %2").arg(layer.name, why));
				return true;
			}
			r.layers.push_back(std::move(layer));
		}
		r.measures = report.value("measures").toObject();
		return true;
	}();
}

}  // namespace fairspline
